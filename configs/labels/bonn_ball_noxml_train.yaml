# Hand-labelled balls on the 45 frames of bonn_ball's training image sets (imageset_430, 432) that have no
# VOC XML (../shared/data/bonn_ball/train); 43 of them here, two left out as ambiguous (0184: a ball in
# a referee's hand, blurred; 1096: a speck far away). The data's README calls those frames "ball not in
# the image", but 28 of the 45 show a ball (at the robot's feet, cut by the image border, blurred by
# a kick): before these labels the model was trained to see no ball there. in_image false: checked,
# no ball visible. Ball class only. Labelled by eye on 4x crops with a 10 px grid (edges to ~2 px).
images:
  frame0618_imageset_430.jpg:
    width: 640
    height: 480
    id: 1
    metadata: {}
    annotations:
    - type: ball
      in_image: true
      vector:
      - [540, 430]
      - [590, 480]
  frame0731_imageset_430.jpg:
    width: 640
    height: 480
    id: 2
    metadata: {}
    annotations:
    - type: ball
      in_image: true
      vector:
      - [236, 385]
      - [300, 447]
  frame0831_imageset_430.jpg:
    width: 640
    height: 480
    id: 3
    metadata: {}
    annotations:
    - type: ball
      in_image: true
      vector:
      - [274, 402]
      - [341, 464]
  frame0837_imageset_430.jpg:
    width: 640
    height: 480
    id: 4
    metadata: {}
    annotations:
    - type: ball
      in_image: true
      vector:
      - [252, 405]
      - [319, 468]
  frame0924_imageset_430.jpg:
    width: 640
    height: 480
    id: 5
    metadata: {}
    annotations:
    - type: ball
      in_image: true
      vector:
      - [264, 403]
      - [333, 470]
      concealed: true
  frame1108_imageset_430.jpg:
    width: 640
    height: 480
    id: 6
    metadata: {}
    annotations:
    - type: ball
      in_image: true
      vector:
      - [412, 391]
      - [459, 435]
      blurred: true
  frame1119_imageset_430.jpg:
    width: 640
    height: 480
    id: 7
    metadata: {}
    annotations:
    - type: ball
      in_image: true
      vector:
      - [312, 171]
      - [349, 206]
  frame1130_imageset_430.jpg:
    width: 640
    height: 480
    id: 8
    metadata: {}
    annotations:
    - type: ball
      in_image: true
      vector:
      - [314, 172]
      - [351, 209]
  frame1154_imageset_430.jpg:
    width: 640
    height: 480
    id: 9
    metadata: {}
    annotations:
    - type: ball
      in_image: true
      vector:
      - [290, 194]
      - [331, 236]
  frame1183_imageset_430.jpg:
    width: 640
    height: 480
    id: 10
    metadata: {}
    annotations:
    - type: ball
      in_image: true
      vector:
      - [283, 228]
      - [321, 273]
  frame1194_imageset_430.jpg:
    width: 640
    height: 480
    id: 11
    metadata: {}
    annotations:
    - type: ball
      in_image: true
      vector:
      - [270, 231]
      - [316, 276]
  frame1209_imageset_430.jpg:
    width: 640
    height: 480
    id: 12
    metadata: {}
    annotations:
    - type: ball
      in_image: true
      vector:
      - [241, 234]
      - [286, 278]
  frame1223_imageset_430.jpg:
    width: 640
    height: 480
    id: 13
    metadata: {}
    annotations:
    - type: ball
      in_image: true
      vector:
      - [224, 248]
      - [258, 280]
      concealed: true
  frame1237_imageset_430.jpg:
    width: 640
    height: 480
    id: 14
    metadata: {}
    annotations:
    - type: ball
      in_image: true
      vector:
      - [149, 257]
      - [191, 302]
  frame1483_imageset_430.jpg:
    width: 640
    height: 480
    id: 15
    metadata: {}
    annotations:
    - type: ball
      in_image: true
      vector:
      - [300, 458]
      - [358, 480]
  frame1491_imageset_430.jpg:
    width: 640
    height: 480
    id: 16
    metadata: {}
    annotations:
    - type: ball
      in_image: true
      vector:
      - [290, 283]
      - [324, 328]
      blurred: true
  frame1588_imageset_430.jpg:
    width: 640
    height: 480
    id: 17
    metadata: {}
    annotations:
    - type: ball
      in_image: true
      vector:
      - [211, 303]
      - [268, 359]
  frame1599_imageset_430.jpg:
    width: 640
    height: 480
    id: 18
    metadata: {}
    annotations:
    - type: ball
      in_image: true
      vector:
      - [206, 319]
      - [265, 376]
  frame1624_imageset_430.jpg:
    width: 640
    height: 480
    id: 19
    metadata: {}
    annotations:
    - type: ball
      in_image: true
      vector:
      - [234, 353]
      - [298, 414]
  frame1630_imageset_430.jpg:
    width: 640
    height: 480
    id: 20
    metadata: {}
    annotations:
    - type: ball
      in_image: true
      vector:
      - [234, 361]
      - [299, 421]
  frame1636_imageset_430.jpg:
    width: 640
    height: 480
    id: 21
    metadata: {}
    annotations:
    - type: ball
      in_image: true
      vector:
      - [231, 361]
      - [295, 421]
  frame1671_imageset_430.jpg:
    width: 640
    height: 480
    id: 22
    metadata: {}
    annotations:
    - type: ball
      in_image: true
      vector:
      - [116, 359]
      - [175, 411]
      blurred: true
  frame1726_imageset_430.jpg:
    width: 640
    height: 480
    id: 23
    metadata: {}
    annotations:
    - type: ball
      in_image: true
      vector:
      - [314, 185]
      - [348, 219]
  frame1800_imageset_430.jpg:
    width: 640
    height: 480
    id: 24
    metadata: {}
    annotations:
    - type: ball
      in_image: true
      vector:
      - [248, 373]
      - [312, 434]
  frame1816_imageset_430.jpg:
    width: 640
    height: 480
    id: 25
    metadata: {}
    annotations:
    - type: ball
      in_image: true
      vector:
      - [271, 415]
      - [338, 480]
  frame1844_imageset_430.jpg:
    width: 640
    height: 480
    id: 26
    metadata: {}
    annotations:
    - type: ball
      in_image: true
      vector:
      - [288, 385]
      - [353, 450]
      blurred: true
  frame1859_imageset_430.jpg:
    width: 640
    height: 480
    id: 27
    metadata: {}
    annotations:
    - type: ball
      in_image: true
      vector:
      - [271, 396]
      - [337, 460]
  frame1877_imageset_430.jpg:
    width: 640
    height: 480
    id: 28
    metadata: {}
    annotations:
    - type: ball
      in_image: true
      vector:
      - [239, 406]
      - [309, 474]
      blurred: true
  frame0000_imageset_430.jpg:
    width: 640
    height: 480
    id: 29
    metadata: {}
    annotations:
    - {type: ball, in_image: false}
  frame0014_imageset_430.jpg:
    width: 640
    height: 480
    id: 30
    metadata: {}
    annotations:
    - {type: ball, in_image: false}
  frame0020_imageset_430.jpg:
    width: 640
    height: 480
    id: 31
    metadata: {}
    annotations:
    - {type: ball, in_image: false}
  frame0039_imageset_430.jpg:
    width: 640
    height: 480
    id: 32
    metadata: {}
    annotations:
    - {type: ball, in_image: false}
  frame0135_imageset_430.jpg:
    width: 640
    height: 480
    id: 33
    metadata: {}
    annotations:
    - {type: ball, in_image: false}
  frame0148_imageset_430.jpg:
    width: 640
    height: 480
    id: 34
    metadata: {}
    annotations:
    - {type: ball, in_image: false}
  frame0157_imageset_430.jpg:
    width: 640
    height: 480
    id: 35
    metadata: {}
    annotations:
    - {type: ball, in_image: false}
  frame0173_imageset_430.jpg:
    width: 640
    height: 480
    id: 36
    metadata: {}
    annotations:
    - {type: ball, in_image: false}
  frame0208_imageset_430.jpg:
    width: 640
    height: 480
    id: 37
    metadata: {}
    annotations:
    - {type: ball, in_image: false}
  frame0220_imageset_430.jpg:
    width: 640
    height: 480
    id: 38
    metadata: {}
    annotations:
    - {type: ball, in_image: false}
  frame0235_imageset_430.jpg:
    width: 640
    height: 480
    id: 39
    metadata: {}
    annotations:
    - {type: ball, in_image: false}
  frame1252_imageset_430.jpg:
    width: 640
    height: 480
    id: 40
    metadata: {}
    annotations:
    - {type: ball, in_image: false}
  frame1268_imageset_430.jpg:
    width: 640
    height: 480
    id: 41
    metadata: {}
    annotations:
    - {type: ball, in_image: false}
  frame1663_imageset_430.jpg:
    width: 640
    height: 480
    id: 42
    metadata: {}
    annotations:
    - {type: ball, in_image: false}
  frame1291_imageset_432.jpg:
    width: 640
    height: 480
    id: 43
    metadata: {}
    annotations:
    - {type: ball, in_image: false}
