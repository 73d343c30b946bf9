# Hand-labelled ball / goal-post / robot boxes on 53 of bonn_seg's training images
# (../shared/data/bonn_seg/image: NimbRo AdultSize head camera, RoboCup 2019 Sydney and the Bonn lab),
# in TORSO-21's format (kind torso21): real AdultSize goal posts, balls and robots beside people.
# Images recorded in the same minute as a validation image (bonn_seg_val_boxes.yaml) are left out,
# so no near-duplicate of a validation frame is trained on. A class without an entry in an image is
# unlabelled there (views from inside a goal, blurred figures at the edge); in_image false means
# checked and absent (people near the field are not robots). Labelled by eye with zoom, anchors
# good to a few pixels. 53 balls, 29 goal posts, 21 robots.
images:
  2019-06-24-10-50-02.jpg:
    width: 640
    height: 480
    id: 1
    metadata: {}
    annotations:
    - type: robot
      in_image: true
      vector:
      - [160, 75]
      - [245, 275]
    - type: goalpost
      in_image: true
      vector:
      - [40, 60]
      - [69, 60]
      - [69, 162]
      - [40, 162]
    - type: goalpost
      in_image: true
      vector:
      - [243, 15]
      - [265, 15]
      - [265, 103]
      - [243, 103]
    - {type: ball, in_image: false}
  2019-07-02-05-53-15.jpg:
    width: 640
    height: 480
    id: 2
    metadata: {}
    annotations:
    - type: ball
      in_image: true
      vector:
      - [202, 173]
      - [214, 187]
    - type: ball
      in_image: true
      vector:
      - [294, 183]
      - [310, 199]
    - type: ball
      in_image: true
      vector:
      - [445, 182]
      - [459, 196]
    - {type: robot, in_image: false}
    - type: goalpost
      in_image: true
      vector:
      - [169, 105]
      - [175, 105]
      - [175, 163]
      - [169, 163]
    - type: goalpost
      in_image: true
      vector:
      - [259, 100]
      - [265, 100]
      - [265, 153]
      - [259, 153]
  2019-07-02-05-53-16.jpg:
    width: 640
    height: 480
    id: 3
    metadata: {}
    annotations:
    - type: ball
      in_image: true
      vector:
      - [227, 182]
      - [239, 194]
    - type: ball
      in_image: true
      vector:
      - [320, 197]
      - [336, 213]
    - type: ball
      in_image: true
      vector:
      - [475, 201]
      - [489, 215]
    - type: ball
      in_image: true
      vector:
      - [532, 213]
      - [546, 227]
    - {type: robot, in_image: false}
    - type: goalpost
      in_image: true
      vector:
      - [195, 110]
      - [201, 110]
      - [201, 168]
      - [195, 168]
    - type: goalpost
      in_image: true
      vector:
      - [286, 105]
      - [292, 105]
      - [292, 165]
      - [286, 165]
  2019-07-02-05-53-17.jpg:
    width: 640
    height: 480
    id: 4
    metadata: {}
    annotations:
    - type: ball
      in_image: true
      vector:
      - [200, 177]
      - [213, 190]
    - type: ball
      in_image: true
      vector:
      - [297, 185]
      - [313, 201]
    - type: ball
      in_image: true
      vector:
      - [461, 184]
      - [475, 198]
    - type: ball
      in_image: true
      vector:
      - [522, 194]
      - [535, 207]
    - {type: robot, in_image: false}
    - type: goalpost
      in_image: true
      vector:
      - [169, 105]
      - [175, 105]
      - [175, 164]
      - [169, 164]
    - type: goalpost
      in_image: true
      vector:
      - [263, 100]
      - [269, 100]
      - [269, 154]
      - [263, 154]
  2019-07-02-05-53-28.jpg:
    width: 640
    height: 480
    id: 5
    metadata: {}
    annotations:
    - type: ball
      in_image: true
      vector:
      - [21, 199]
      - [41, 226]
    - type: ball
      in_image: true
      vector:
      - [274, 180]
      - [302, 206]
    - type: ball
      in_image: true
      vector:
      - [488, 192]
      - [508, 212]
    - type: ball
      in_image: true
      vector:
      - [563, 213]
      - [581, 231]
    - {type: robot, in_image: false}
  2019-07-02-05-53-30.jpg:
    width: 640
    height: 480
    id: 6
    metadata: {}
    annotations:
    - type: ball
      in_image: true
      vector:
      - [199, 190]
      - [215, 207]
    - type: ball
      in_image: true
      vector:
      - [333, 180]
      - [353, 206]
    - {type: robot, in_image: false}
    - type: goalpost
      in_image: true
      vector:
      - [243, 48]
      - [249, 48]
      - [249, 135]
      - [243, 135]
    - type: goalpost
      in_image: true
      vector:
      - [372, 48]
      - [378, 48]
      - [378, 145]
      - [372, 145]
  2019-07-02-05-53-36.jpg:
    width: 640
    height: 480
    id: 7
    metadata: {}
    annotations:
    - type: ball
      in_image: true
      vector:
      - [296, 206]
      - [340, 246]
    - {type: robot, in_image: false}
    - type: goalpost
      in_image: true
      vector:
      - [206, 14]
      - [214, 14]
      - [214, 93]
      - [206, 93]
    - type: goalpost
      in_image: true
      vector:
      - [377, 28]
      - [385, 28]
      - [385, 99]
      - [377, 99]
  2019-07-02-05-53-44.jpg:
    width: 640
    height: 480
    id: 8
    metadata: {}
    annotations:
    - type: ball
      in_image: true
      vector:
      - [283, 244]
      - [319, 270]
    - {type: robot, in_image: false}
    - type: goalpost
      in_image: true
      vector:
      - [324, 61]
      - [332, 61]
      - [332, 151]
      - [324, 151]
    - type: goalpost
      in_image: true
      vector:
      - [87, 83]
      - [95, 83]
      - [95, 172]
      - [87, 172]
  2019-07-02-05-53-49.jpg:
    width: 640
    height: 480
    id: 9
    metadata: {}
    annotations:
    - type: ball
      in_image: true
      vector:
      - [288, 221]
      - [333, 258]
  2019-07-02-05-53-52.jpg:
    width: 640
    height: 480
    id: 10
    metadata: {}
    annotations:
    - type: ball
      in_image: true
      vector:
      - [362, 350]
      - [428, 400]
    - {type: robot, in_image: false}
  2019-07-02-05-57-05.jpg:
    width: 640
    height: 480
    id: 11
    metadata: {}
    annotations:
    - type: ball
      in_image: true
      vector:
      - [336, 191]
      - [350, 205]
    - {type: robot, in_image: false}
    - type: goalpost
      in_image: true
      vector:
      - [347, 65]
      - [353, 65]
      - [353, 197]
      - [347, 197]
    - type: goalpost
      in_image: true
      vector:
      - [530, 95]
      - [538, 95]
      - [538, 233]
      - [530, 233]
  2019-07-02-05-57-06.jpg:
    width: 640
    height: 480
    id: 12
    metadata: {}
    annotations:
    - type: ball
      in_image: true
      vector:
      - [325, 186]
      - [340, 201]
    - {type: robot, in_image: false}
    - type: goalpost
      in_image: true
      vector:
      - [340, 125]
      - [348, 125]
      - [348, 190]
      - [340, 190]
    - type: goalpost
      in_image: true
      vector:
      - [531, 144]
      - [539, 144]
      - [539, 240]
      - [531, 240]
  2019-07-02-05-57-07.jpg:
    width: 640
    height: 480
    id: 13
    metadata: {}
    annotations:
    - type: ball
      in_image: true
      vector:
      - [333, 192]
      - [353, 212]
    - {type: robot, in_image: false}
    - type: goalpost
      in_image: true
      vector:
      - [336, 66]
      - [344, 66]
      - [344, 185]
      - [336, 185]
    - type: goalpost
      in_image: true
      vector:
      - [543, 127]
      - [551, 127]
      - [551, 237]
      - [543, 237]
  2019-07-02-05-57-08.jpg:
    width: 640
    height: 480
    id: 14
    metadata: {}
    annotations:
    - type: ball
      in_image: true
      vector:
      - [301, 208]
      - [321, 228]
    - {type: robot, in_image: false}
  2019-07-02-05-57-09.jpg:
    width: 640
    height: 480
    id: 15
    metadata: {}
    annotations:
    - type: ball
      in_image: true
      vector:
      - [258, 232]
      - [302, 276]
    - {type: robot, in_image: false}
  2019-07-02-05-57-10.jpg:
    width: 640
    height: 480
    id: 16
    metadata: {}
    annotations:
    - type: ball
      in_image: true
      vector:
      - [254, 270]
      - [304, 318]
    - type: ball
      in_image: true
      vector:
      - [90, 112]
      - [124, 168]
    - {type: robot, in_image: false}
    - type: goalpost
      in_image: true
      vector:
      - [394, 52]
      - [402, 52]
      - [402, 137]
      - [394, 137]
  2019-07-02-05-57-11.jpg:
    width: 640
    height: 480
    id: 17
    metadata: {}
    annotations:
    - type: ball
      in_image: true
      vector:
      - [138, 372]
      - [190, 438]
    - {type: robot, in_image: false}
    - type: goalpost
      in_image: true
      vector:
      - [366, 67]
      - [374, 67]
      - [374, 137]
      - [366, 137]
    - type: goalpost
      in_image: true
      vector:
      - [611, 140]
      - [619, 140]
      - [619, 230]
      - [611, 230]
  2019-07-02-05-57-30.jpg:
    width: 640
    height: 480
    id: 18
    metadata: {}
    annotations:
    - type: ball
      in_image: true
      vector:
      - [130, 183]
      - [162, 213]
    - type: ball
      in_image: true
      vector:
      - [292, 183]
      - [316, 207]
    - {type: robot, in_image: false}
    - {type: goalpost, in_image: false}
  2019-07-02-06-01-11.jpg:
    width: 640
    height: 480
    id: 19
    metadata: {}
    annotations:
    - {type: ball, in_image: false}
    - {type: goalpost, in_image: false}
  2019-07-02-06-01-12.jpg:
    width: 640
    height: 480
    id: 20
    metadata: {}
    annotations:
    - type: ball
      in_image: true
      vector:
      - [619, 209]
      - [631, 221]
    - {type: robot, in_image: false}
    - {type: goalpost, in_image: false}
  2019-07-02-06-01-34.jpg:
    width: 640
    height: 480
    id: 21
    metadata: {}
    annotations:
    - {type: ball, in_image: false}
    - {type: robot, in_image: false}
    - {type: goalpost, in_image: false}
  2019-07-02-06-01-35.jpg:
    width: 640
    height: 480
    id: 22
    metadata: {}
    annotations:
    - {type: ball, in_image: false}
    - {type: robot, in_image: false}
    - {type: goalpost, in_image: false}
  2019-07-02-06-01-36.jpg:
    width: 640
    height: 480
    id: 23
    metadata: {}
    annotations:
    - {type: ball, in_image: false}
    - {type: robot, in_image: false}
    - {type: goalpost, in_image: false}
  2019-07-02-06-01-37.jpg:
    width: 640
    height: 480
    id: 24
    metadata: {}
    annotations:
    - {type: ball, in_image: false}
    - {type: robot, in_image: false}
    - {type: goalpost, in_image: false}
  2019-07-02-06-54-09.jpg:
    width: 640
    height: 480
    id: 25
    metadata: {}
    annotations:
    - type: robot
      in_image: true
      vector:
      - [128, 0]
      - [195, 185]
    - type: ball
      in_image: true
      vector:
      - [92, 200]
      - [120, 228]
  2019-07-02-06-54-10.jpg:
    width: 640
    height: 480
    id: 26
    metadata: {}
    annotations:
    - type: robot
      in_image: true
      vector:
      - [135, 15]
      - [198, 198]
    - type: ball
      in_image: true
      vector:
      - [88, 197]
      - [124, 234]
  2019-07-02-06-54-11.jpg:
    width: 640
    height: 480
    id: 27
    metadata: {}
    annotations:
    - type: robot
      in_image: true
      vector:
      - [98, 0]
      - [161, 167]
    - type: ball
      in_image: true
      vector:
      - [92, 198]
      - [120, 230]
  2019-07-02-06-54-12.jpg:
    width: 640
    height: 480
    id: 28
    metadata: {}
    annotations:
    - type: robot
      in_image: true
      vector:
      - [66, 15]
      - [150, 228]
    - {type: ball, in_image: false}
  2019-07-02-06-55-02.jpg:
    width: 640
    height: 480
    id: 29
    metadata: {}
    annotations:
    - {type: ball, in_image: false}
    - {type: goalpost, in_image: false}
  2019-07-02-06-55-35.jpg:
    width: 640
    height: 480
    id: 30
    metadata: {}
    annotations:
    - type: ball
      in_image: true
      vector:
      - [580, 300]
      - [614, 336]
    - type: ball
      in_image: true
      vector:
      - [146, 73]
      - [154, 81]
    - type: goalpost
      in_image: true
      vector:
      - [149, 20]
      - [155, 20]
      - [155, 80]
      - [149, 80]
  2019-07-02-06-58-47.jpg:
    width: 640
    height: 480
    id: 31
    metadata: {}
    annotations:
    - {type: ball, in_image: false}
    - {type: robot, in_image: false}
    - {type: goalpost, in_image: false}
  2019-07-05-01-01-42-785.jpg:
    width: 640
    height: 480
    id: 32
    metadata: {}
    annotations:
    - type: robot
      in_image: true
      vector:
      - [258, 100]
      - [322, 292]
    - type: robot
      in_image: true
      vector:
      - [357, 110]
      - [400, 205]
    - {type: ball, in_image: false}
  2019-07-05-01-12-08-418.jpg:
    width: 640
    height: 480
    id: 33
    metadata: {}
    annotations:
    - type: ball
      in_image: true
      vector:
      - [256, 164]
      - [268, 176]
    - {type: goalpost, in_image: false}
  2019-07-05-01-12-19-931.jpg:
    width: 640
    height: 480
    id: 34
    metadata: {}
    annotations:
    - type: robot
      in_image: true
      vector:
      - [185, 70]
      - [258, 250]
    - type: ball
      in_image: true
      vector:
      - [232, 228]
      - [258, 253]
    - {type: goalpost, in_image: false}
  2019-07-05-01-13-07-687.jpg:
    width: 640
    height: 480
    id: 35
    metadata: {}
    annotations:
    - type: robot
      in_image: true
      vector:
      - [75, 100]
      - [170, 248]
    - type: ball
      in_image: true
      vector:
      - [236, 205]
      - [270, 240]
    - type: goalpost
      in_image: true
      vector:
      - [353, 102]
      - [361, 102]
      - [361, 228]
      - [353, 228]
  2019-07-05-01-13-13-643.jpg:
    width: 640
    height: 480
    id: 36
    metadata: {}
    annotations:
    - type: ball
      in_image: true
      vector:
      - [286, 372]
      - [342, 440]
    - {type: robot, in_image: false}
  2019-07-05-01-13-15-721.jpg:
    width: 640
    height: 480
    id: 37
    metadata: {}
    annotations:
    - type: ball
      in_image: true
      vector:
      - [316, 388]
      - [370, 432]
    - {type: robot, in_image: false}
  2019-07-05-01-23-48-450.jpg:
    width: 640
    height: 480
    id: 38
    metadata: {}
    annotations:
    - type: robot
      in_image: true
      vector:
      - [440, 10]
      - [495, 205]
    - type: ball
      in_image: true
      vector:
      - [232, 250]
      - [268, 285]
    - type: goalpost
      in_image: true
      vector:
      - [200, 0]
      - [214, 0]
      - [247, 272]
      - [233, 272]
  2019-07-05-01-23-49-283.jpg:
    width: 640
    height: 480
    id: 39
    metadata: {}
    annotations:
    - type: robot
      in_image: true
      vector:
      - [455, 75]
      - [520, 255]
    - type: ball
      in_image: true
      vector:
      - [250, 295]
      - [290, 335]
    - type: goalpost
      in_image: true
      vector:
      - [228, 0]
      - [244, 0]
      - [275, 298]
      - [259, 298]
  2019-07-05-01-23-50-519.jpg:
    width: 640
    height: 480
    id: 40
    metadata: {}
    annotations:
    - type: robot
      in_image: true
      vector:
      - [430, 50]
      - [505, 255]
    - type: ball
      in_image: true
      vector:
      - [234, 325]
      - [290, 385]
  2019-07-05-01-23-52-011.jpg:
    width: 640
    height: 480
    id: 41
    metadata: {}
    annotations:
    - type: robot
      in_image: true
      vector:
      - [362, 35]
      - [425, 228]
    - type: ball
      in_image: true
      vector:
      - [186, 372]
      - [248, 432]
  2019-07-05-01-23-54-044.jpg:
    width: 640
    height: 480
    id: 42
    metadata: {}
    annotations:
    - type: robot
      in_image: true
      vector:
      - [440, 100]
      - [575, 305]
    - type: ball
      in_image: true
      vector:
      - [248, 408]
      - [314, 467]
  2019-07-05-01-23-55-599.jpg:
    width: 640
    height: 480
    id: 43
    metadata: {}
    annotations:
    - type: robot
      in_image: true
      vector:
      - [455, 160]
      - [565, 360]
    - type: ball
      in_image: true
      vector:
      - [260, 400]
      - [328, 469]
  2019-07-05-01-23-56-648.jpg:
    width: 640
    height: 480
    id: 44
    metadata: {}
    annotations:
    - type: robot
      in_image: true
      vector:
      - [445, 0]
      - [640, 330]
    - type: ball
      in_image: true
      vector:
      - [247, 400]
      - [298, 442]
  2019-07-05-01-23-57-852.jpg:
    width: 640
    height: 480
    id: 45
    metadata: {}
    annotations:
    - type: robot
      in_image: true
      vector:
      - [485, 240]
      - [640, 420]
    - type: ball
      in_image: true
      vector:
      - [258, 301]
      - [315, 348]
  2019-07-05-01-23-59-189.jpg:
    width: 640
    height: 480
    id: 46
    metadata: {}
    annotations:
    - type: robot
      in_image: true
      vector:
      - [478, 300]
      - [610, 470]
    - type: ball
      in_image: true
      vector:
      - [252, 358]
      - [318, 410]
  2019-07-05-01-24-02-520.jpg:
    width: 640
    height: 480
    id: 47
    metadata: {}
    annotations:
    - type: robot
      in_image: true
      vector:
      - [440, 80]
      - [640, 440]
    - type: ball
      in_image: true
      vector:
      - [185, 425]
      - [245, 475]
  2019-07-07-08-33-33-481.jpg:
    width: 640
    height: 480
    id: 48
    metadata: {}
    annotations:
    - type: ball
      in_image: true
      vector:
      - [277, 184]
      - [290, 197]
    - type: goalpost
      in_image: true
      vector:
      - [541, 127]
      - [549, 127]
      - [549, 222]
      - [541, 222]
  2019-07-07-08-36-01-251.jpg:
    width: 640
    height: 480
    id: 49
    metadata: {}
    annotations:
    - {type: ball, in_image: false}
    - {type: goalpost, in_image: false}
  2019-07-07-08-36-30-003.jpg:
    width: 640
    height: 480
    id: 50
    metadata: {}
    annotations:
    - type: goalpost
      in_image: true
      vector:
      - [209, 166]
      - [217, 166]
      - [217, 250]
      - [209, 250]
    - {type: ball, in_image: false}
    - {type: robot, in_image: false}
  2019-07-07-08-36-31-091.jpg:
    width: 640
    height: 480
    id: 51
    metadata: {}
    annotations:
    - {type: ball, in_image: false}
    - {type: robot, in_image: false}
  2019-07-07-08-36-49-577.jpg:
    width: 640
    height: 480
    id: 52
    metadata: {}
    annotations:
    - type: robot
      in_image: true
      vector:
      - [213, 40]
      - [272, 205]
    - {type: ball, in_image: false}
    - {type: goalpost, in_image: false}
  2019-07-07-08-36-59-067.jpg:
    width: 640
    height: 480
    id: 53
    metadata: {}
    annotations:
    - type: robot
      in_image: true
      vector:
      - [265, 60]
      - [345, 207]
    - {type: ball, in_image: false}
    - {type: goalpost, in_image: false}
