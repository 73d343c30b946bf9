# Hand-labelled ball / goal-post / robot boxes on the 12 images of bonn_seg's validation split
# (../shared/data/bonn_seg/image: NimbRo AdultSize head camera, RoboCup 2019 Sydney and the Bonn lab),
# in TORSO-21's format (kind torso21). The only real AdultSize goal posts we can validate on.
# A class without an entry in an image is unlabelled there (ambiguous views: from inside a goal,
# blurred figures at the edge); in_image false means checked and absent. Labelled by eye at 2x zoom:
# anchors are good to a few pixels, well within eval's match distance (10 px at 384x288, ~17 px here).
#   unified-net eval --data torso21:configs/labels/bonn_seg_val_boxes.yaml --images ../shared/data/bonn_seg/image
images:
  2019-06-24-10-49-21.jpg:
    width: 640
    height: 480
    id: 1
    metadata: {}
    annotations:
    - type: robot
      in_image: true
      vector:
      - [290, 250]
      - [382, 455]
    - type: goalpost
      in_image: true
      vector:
      - [186, 190]
      - [206, 190]
      - [206, 297]
      - [186, 297]
    - type: goalpost
      in_image: true
      vector:
      - [377, 228]
      - [400, 228]
      - [400, 295]
      - [377, 295]
    - {type: ball, in_image: false}
  2019-07-02-06-53-42.jpg:
    width: 640
    height: 480
    id: 2
    metadata: {}
    annotations:
    - type: robot
      in_image: true
      vector:
      - [211, 0]
      - [267, 92]
    - type: ball
      in_image: true
      vector:
      - [66, 202]
      - [108, 232]
  2019-07-02-06-56-21.jpg:
    width: 640
    height: 480
    id: 3
    metadata: {}
    annotations:
    - type: robot
      in_image: true
      vector:
      - [15, 55]
      - [140, 262]
    - {type: ball, in_image: false}
    - type: goalpost
      in_image: true
      vector:
      - [510, 25]
      - [520, 25]
      - [503, 99]
      - [494, 99]
    - type: goalpost
      in_image: true
      vector:
      - [625, 75]
      - [635, 75]
      - [610, 152]
      - [600, 152]
  2019-07-02-06-56-51.jpg:
    width: 640
    height: 480
    id: 4
    metadata: {}
    annotations:
    - type: ball
      in_image: true
      vector:
      - [329, 28]
      - [339, 37]
    - type: goalpost
      in_image: true
      vector:
      - [216, 5]
      - [224, 5]
      - [224, 42]
      - [216, 42]
    - type: goalpost
      in_image: true
      vector:
      - [336, 0]
      - [344, 0]
      - [344, 36]
      - [336, 36]
  2019-07-05-01-00-04-762.jpg:
    width: 640
    height: 480
    id: 5
    metadata: {}
    annotations:
    - type: ball
      in_image: true
      vector:
      - [228, 250]
      - [279, 302]
    - type: goalpost
      in_image: true
      vector:
      - [325, 0]
      - [335, 0]
      - [335, 158]
      - [325, 158]
    - {type: robot, in_image: false}
  2019-07-05-01-00-09-542.jpg:
    width: 640
    height: 480
    id: 6
    metadata: {}
    annotations:
    - type: ball
      in_image: true
      vector:
      - [252, 187]
      - [304, 242]
    - {type: robot, in_image: false}
  2019-07-05-01-00-10-456.jpg:
    width: 640
    height: 480
    id: 7
    metadata: {}
    annotations:
    - type: ball
      in_image: true
      vector:
      - [273, 290]
      - [328, 345]
    - {type: robot, in_image: false}
  2019-07-05-01-22-38-816.jpg:
    width: 640
    height: 480
    id: 8
    metadata: {}
    annotations:
    - type: ball
      in_image: true
      vector:
      - [262, 405]
      - [326, 462]
    - {type: robot, in_image: false}
    - {type: goalpost, in_image: false}
  2019-07-05-01-22-43-021.jpg:
    width: 640
    height: 480
    id: 9
    metadata: {}
    annotations:
    - type: ball
      in_image: true
      vector:
      - [201, 410]
      - [262, 472]
  2019-07-05-01-28-36-872.jpg:
    width: 640
    height: 480
    id: 10
    metadata: {}
    annotations:
    - type: goalpost
      in_image: true
      vector:
      - [322, 0]
      - [333, 0]
      - [333, 165]
      - [322, 165]
    - {type: ball, in_image: false}
    - {type: robot, in_image: false}
  2019-07-05-01-28-43-252.jpg:
    width: 640
    height: 480
    id: 11
    metadata: {}
    annotations:
    - {type: ball, in_image: false}
    - {type: robot, in_image: false}
  2019-07-05-09-16-08-283.jpg:
    width: 640
    height: 480
    id: 12
    metadata: {}
    annotations:
    - type: robot
      in_image: true
      vector:
      - [237, 64]
      - [283, 168]
    - {type: ball, in_image: false}
    - {type: goalpost, in_image: false}
