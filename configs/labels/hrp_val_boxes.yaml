# Hand-labelled ball and goal-post boxes on 16 HumanoidRobotPose validation images (4-6 per video of
# its validation split, ../shared/data/hrp/images), in TORSO-21's format (kind torso21): real balls and
# TeenSize/AdultSize goal posts of other halls, for validation only. Robots come from the poses (the
# hrp source), so this file labels only ball and goalpost. A class without an entry in an image is
# unlabelled there; in_image false means checked and absent. 14 balls, 8 goal posts.
images:
  0469.jpg:
    width: 640
    height: 480
    id: 1
    metadata: {}
    annotations:
    - type: ball
      in_image: true
      vector:
      - [273, 362]
      - [312, 398]
    - type: goalpost
      in_image: true
      vector:
      - [603, 70]
      - [628, 70]
      - [628, 302]
      - [603, 302]
  0475.jpg:
    width: 640
    height: 480
    id: 2
    metadata: {}
    annotations:
    - type: ball
      in_image: true
      vector:
      - [318, 355]
      - [365, 398]
  0481.jpg:
    width: 640
    height: 480
    id: 3
    metadata: {}
    annotations:
    - type: ball
      in_image: true
      vector:
      - [246, 379]
      - [287, 428]
    - type: goalpost
      in_image: true
      vector:
      - [229, 30]
      - [242, 30]
      - [242, 271]
      - [229, 271]
    - type: goalpost
      in_image: true
      vector:
      - [483, 30]
      - [496, 30]
      - [496, 276]
      - [483, 276]
  0488.jpg:
    width: 640
    height: 480
    id: 4
    metadata: {}
    annotations:
    - type: ball
      in_image: true
      vector:
      - [241, 358]
      - [283, 408]
    - type: goalpost
      in_image: true
      vector:
      - [231, 20]
      - [244, 20]
      - [244, 251]
      - [231, 251]
    - type: goalpost
      in_image: true
      vector:
      - [482, 20]
      - [496, 20]
      - [496, 266]
      - [482, 266]
  0494.jpg:
    width: 640
    height: 480
    id: 5
    metadata: {}
    annotations:
    - type: ball
      in_image: true
      vector:
      - [158, 368]
      - [207, 425]
    - type: goalpost
      in_image: true
      vector:
      - [45, 0]
      - [86, 0]
      - [86, 398]
      - [45, 398]
    - type: goalpost
      in_image: true
      vector:
      - [563, 40]
      - [580, 40]
      - [580, 168]
      - [563, 168]
  0500.jpg:
    width: 640
    height: 480
    id: 6
    metadata: {}
    annotations:
    - type: ball
      in_image: true
      vector:
      - [211, 347]
      - [253, 398]
    - type: goalpost
      in_image: true
      vector:
      - [104, 0]
      - [141, 0]
      - [141, 383]
      - [104, 383]
  0505.jpg:
    width: 640
    height: 480
    id: 7
    metadata: {}
    annotations:
    - type: ball
      in_image: true
      vector:
      - [115, 374]
      - [178, 436]
    - {type: goalpost, in_image: false}
  0508.jpg:
    width: 640
    height: 480
    id: 8
    metadata: {}
    annotations:
    - type: ball
      in_image: true
      vector:
      - [135, 349]
      - [181, 395]
    - {type: goalpost, in_image: false}
  0510.jpg:
    width: 640
    height: 480
    id: 9
    metadata: {}
    annotations:
    - type: ball
      in_image: true
      vector:
      - [485, 295]
      - [523, 337]
    - {type: goalpost, in_image: false}
  0513.jpg:
    width: 640
    height: 480
    id: 10
    metadata: {}
    annotations:
    - type: ball
      in_image: true
      vector:
      - [289, 311]
      - [343, 383]
  1743.jpg:
    width: 640
    height: 480
    id: 11
    metadata: {}
    annotations:
    - type: ball
      in_image: true
      vector:
      - [115, 400]
      - [162, 452]
    - {type: goalpost, in_image: false}
  1756.jpg:
    width: 640
    height: 480
    id: 12
    metadata: {}
    annotations:
    - type: ball
      in_image: true
      vector:
      - [189, 188]
      - [217, 214]
    - {type: goalpost, in_image: false}
  1769.jpg:
    width: 640
    height: 480
    id: 13
    metadata: {}
    annotations:
    - type: ball
      in_image: true
      vector:
      - [277, 254]
      - [292, 272]
    - {type: goalpost, in_image: false}
  1782.jpg:
    width: 640
    height: 480
    id: 14
    metadata: {}
    annotations:
    - {type: ball, in_image: false}
  1795.jpg:
    width: 640
    height: 480
    id: 15
    metadata: {}
    annotations:
    - {type: ball, in_image: false}
  1808.jpg:
    width: 640
    height: 480
    id: 16
    metadata: {}
    annotations:
    - type: ball
      in_image: true
      vector:
      - [180, 301]
      - [196, 318]
