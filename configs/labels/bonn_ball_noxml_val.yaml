# Hand-labelled balls on the 19 frames of bonn_ball's validation image set (imageset_431) that have no
# VOC XML (../shared/data/bonn_ball/train). The data's README calls those frames "ball not in the
# image", but 17 of the 19 show a ball (most at a person's or the robot's feet): they are
# unlabelled, not negatives, so configs/unified.yaml reads bonn_ball with missing_xml: skip and
# these frames from here. in_image false: checked, no ball visible. Ball class only (robots and goal
# posts unlabelled). Labelled by eye on 4x crops with a 10 px grid: box edges good to about 2 px.
#   unified-net eval --data torso21:configs/labels/bonn_ball_noxml_val.yaml --images ../shared/data/bonn_ball/train
images:
  frame0260_imageset_431.jpg:
    width: 640
    height: 480
    id: 1
    metadata: {}
    annotations:
    - type: ball
      in_image: true
      vector:
      - [321, 144]
      - [362, 185]
  frame0280_imageset_431.jpg:
    width: 640
    height: 480
    id: 2
    metadata: {}
    annotations:
    - type: ball
      in_image: true
      vector:
      - [273, 250]
      - [330, 307]
  frame0317_imageset_431.jpg:
    width: 640
    height: 480
    id: 3
    metadata: {}
    annotations:
    - type: ball
      in_image: true
      vector:
      - [247, 324]
      - [309, 386]
      concealed: true
  frame0354_imageset_431.jpg:
    width: 640
    height: 480
    id: 4
    metadata: {}
    annotations:
    - type: ball
      in_image: true
      vector:
      - [278, 300]
      - [339, 359]
  frame0364_imageset_431.jpg:
    width: 640
    height: 480
    id: 5
    metadata: {}
    annotations:
    - type: ball
      in_image: true
      vector:
      - [279, 358]
      - [344, 420]
  frame0428_imageset_431.jpg:
    width: 640
    height: 480
    id: 6
    metadata: {}
    annotations:
    - type: ball
      in_image: true
      vector:
      - [71, 177]
      - [104, 210]
  frame0448_imageset_431.jpg:
    width: 640
    height: 480
    id: 7
    metadata: {}
    annotations:
    - type: ball
      in_image: true
      vector:
      - [315, 114]
      - [351, 150]
  frame0513_imageset_431.jpg:
    width: 640
    height: 480
    id: 8
    metadata: {}
    annotations:
    - type: ball
      in_image: true
      vector:
      - [225, 297]
      - [285, 356]
  frame0524_imageset_431.jpg:
    width: 640
    height: 480
    id: 9
    metadata: {}
    annotations:
    - type: ball
      in_image: true
      vector:
      - [256, 311]
      - [318, 373]
  frame0550_imageset_431.jpg:
    width: 640
    height: 480
    id: 10
    metadata: {}
    annotations:
    - type: ball
      in_image: true
      vector:
      - [263, 289]
      - [323, 347]
  frame0554_imageset_431.jpg:
    width: 640
    height: 480
    id: 11
    metadata: {}
    annotations:
    - type: ball
      in_image: true
      vector:
      - [267, 291]
      - [327, 350]
      concealed: true
  frame0648_imageset_431.jpg:
    width: 640
    height: 480
    id: 12
    metadata: {}
    annotations:
    - type: ball
      in_image: true
      vector:
      - [295, 317]
      - [357, 380]
  frame0676_imageset_431.jpg:
    width: 640
    height: 480
    id: 13
    metadata: {}
    annotations:
    - type: ball
      in_image: true
      vector:
      - [297, 308]
      - [360, 369]
      concealed: true
  frame0685_imageset_431.jpg:
    width: 640
    height: 480
    id: 14
    metadata: {}
    annotations:
    - type: ball
      in_image: true
      vector:
      - [212, 156]
      - [256, 199]
  frame0746_imageset_431.jpg:
    width: 640
    height: 480
    id: 15
    metadata: {}
    annotations:
    - type: ball
      in_image: true
      vector:
      - [335, 357]
      - [401, 421]
  frame0759_imageset_431.jpg:
    width: 640
    height: 480
    id: 16
    metadata: {}
    annotations:
    - type: ball
      in_image: true
      vector:
      - [347, 368]
      - [409, 429]
  frame0899_imageset_431.jpg:
    width: 640
    height: 480
    id: 17
    metadata: {}
    annotations:
    - type: ball
      in_image: true
      vector:
      - [275, 428]
      - [325, 476]
  frame0842_imageset_431.jpg:
    width: 640
    height: 480
    id: 18
    metadata: {}
    annotations:
    - {type: ball, in_image: false}
  frame0848_imageset_431.jpg:
    width: 640
    height: 480
    id: 19
    metadata: {}
    annotations:
    - {type: ball, in_image: false}
