# Hand-labelled ball / goal-post / robot boxes on the 9 frames of ../shared/data/frames (bit-bots/YOEO
# samples: other teams' KidSize robots, RoboCup 2018-2019 halls, 640x360 and 800x600), in TORSO-21's
# format (kind torso21). Validation only: a first look at other teams' cameras, too small for more.
# A class without an entry in an image is unlabelled there; in_image false means checked and absent.
#   unified-net eval --data torso21:configs/labels/frames_boxes.yaml --images ../shared/data/frames
images:
  frame0256.jpg:
    width: 640
    height: 360
    id: 1
    metadata: {}
    annotations:
    - type: robot
      in_image: true
      vector:
      - [418, 5]
      - [458, 76]
    - type: ball
      in_image: true
      vector:
      - [355, 65]
      - [371, 81]
  frame1563.jpg:
    width: 640
    height: 360
    id: 2
    metadata: {}
    annotations:
    - type: ball
      in_image: true
      vector:
      - [249, 127]
      - [377, 230]
    - {type: robot, in_image: false}
    - {type: goalpost, in_image: false}
  frame2146.jpg:
    width: 640
    height: 360
    id: 3
    metadata: {}
    annotations:
    - type: robot
      in_image: true
      vector:
      - [412, 60]
      - [458, 165]
    - type: ball
      in_image: true
      vector:
      - [474, 127]
      - [486, 139]
    - type: goalpost
      in_image: true
      vector:
      - [242, 0]
      - [265, 0]
      - [265, 205]
      - [242, 205]
    - type: goalpost
      in_image: true
      vector:
      - [455, 0]
      - [466, 0]
      - [466, 120]
      - [455, 120]
  frame2150.jpg:
    width: 640
    height: 360
    id: 4
    metadata: {}
    annotations:
    - type: robot
      in_image: true
      vector:
      - [390, 98]
      - [422, 197]
    - type: robot
      in_image: true
      vector:
      - [598, 120]
      - [640, 205]
    - type: ball
      in_image: true
      vector:
      - [448, 163]
      - [462, 177]
    - type: goalpost
      in_image: true
      vector:
      - [205, 0]
      - [240, 0]
      - [240, 240]
      - [205, 240]
    - type: goalpost
      in_image: true
      vector:
      - [430, 0]
      - [445, 0]
      - [445, 155]
      - [430, 155]
  frame6554.jpg:
    width: 640
    height: 360
    id: 5
    metadata: {}
    annotations:
    - type: robot
      in_image: true
      vector:
      - [575, 120]
      - [630, 215]
    - type: ball
      in_image: true
      vector:
      - [617, 195]
      - [637, 215]
    - type: goalpost
      in_image: true
      vector:
      - [151, 85]
      - [165, 85]
      - [165, 205]
      - [151, 205]
    - type: goalpost
      in_image: true
      vector:
      - [352, 80]
      - [364, 80]
      - [364, 142]
      - [352, 142]
  montreal-game02_aa_000001.png:
    width: 800
    height: 600
    id: 6
    metadata: {}
    annotations:
    - type: robot
      in_image: true
      vector:
      - [88, 169]
      - [131, 306]
    - type: robot
      in_image: true
      vector:
      - [530, 195]
      - [570, 288]
    - type: ball
      in_image: true
      vector:
      - [301, 315]
      - [332, 348]
    - type: goalpost
      in_image: true
      vector:
      - [451, 0]
      - [468, 0]
      - [468, 262]
      - [451, 262]
    - type: goalpost
      in_image: true
      vector:
      - [692, 0]
      - [720, 0]
      - [720, 312]
      - [692, 312]
  montreal-game02_ad_000165.png:
    width: 800
    height: 600
    id: 7
    metadata: {}
    annotations:
    - type: robot
      in_image: true
      vector:
      - [568, 40]
      - [614, 148]
    - type: robot
      in_image: true
      vector:
      - [200, 13]
      - [250, 190]
    - type: robot
      in_image: true
      vector:
      - [0, 0]
      - [35, 125]
    - type: ball
      in_image: true
      vector:
      - [385, 125]
      - [413, 153]
    - type: goalpost
      in_image: true
      vector:
      - [505, 0]
      - [525, 0]
      - [525, 112]
      - [505, 112]
    - type: goalpost
      in_image: true
      vector:
      - [742, 0]
      - [780, 0]
      - [780, 197]
      - [742, 197]
  sequences_jasper_kicking_euro_ball_00072.png:
    width: 800
    height: 600
    id: 8
    metadata: {}
    annotations:
    - type: robot
      in_image: true
      vector:
      - [27, 85]
      - [115, 260]
    - type: robot
      in_image: true
      vector:
      - [317, 67]
      - [357, 142]
    - type: ball
      in_image: true
      vector:
      - [596, 293]
      - [686, 352]
    - {type: goalpost, in_image: false}
  sequences_jasper_kicking_euro_ball_00358.png:
    width: 800
    height: 600
    id: 9
    metadata: {}
    annotations:
    - type: robot
      in_image: true
      vector:
      - [77, 5]
      - [172, 202]
    - type: robot
      in_image: true
      vector:
      - [450, 5]
      - [483, 90]
    - type: ball
      in_image: true
      vector:
      - [405, 110]
      - [438, 138]
    - {type: goalpost, in_image: false}
