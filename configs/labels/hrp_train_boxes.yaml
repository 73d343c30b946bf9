# Hand-labelled ball and goal-post boxes on 119 HumanoidRobotPose training images (6 per video of its
# training split, ../shared/data/hrp/images), in TORSO-21's format (kind torso21): real balls and
# posts from many teams' videos, labs and halls (some lab videos have the old blue/yellow posts;
# their red balls are left unlabelled). Robots come from the poses (the coco_keypoints source), so
# this file labels only ball and goalpost. A class without an entry in an image is unlabelled there
# (a post whose foot is out of view, an unclear far goal); in_image false means checked and absent.
# 70 balls, 53 goal posts. (Run 6 trained on the first 59 images, 3 per video: commit 303e3f9.)
images:
  0024.jpg:
    width: 640
    height: 480
    id: 1
    metadata: {}
    annotations:
    - {type: ball, in_image: false}
    - type: goalpost
      in_image: true
      vector:
      - [15, 0]
      - [45, 0]
      - [45, 315]
      - [15, 315]
    - type: goalpost
      in_image: true
      vector:
      - [287, 0]
      - [312, 0]
      - [312, 262]
      - [287, 262]
  0051.jpg:
    width: 640
    height: 480
    id: 2
    metadata: {}
    annotations:
    - type: ball
      in_image: true
      vector:
      - [177, 232]
      - [222, 286]
    - type: goalpost
      in_image: true
      vector:
      - [160, 0]
      - [190, 0]
      - [190, 210]
      - [160, 210]
  0080.jpg:
    width: 640
    height: 480
    id: 3
    metadata: {}
    annotations:
    - type: ball
      in_image: true
      vector:
      - [430, 322]
      - [490, 405]
    - type: goalpost
      in_image: true
      vector:
      - [70, 0]
      - [90, 0]
      - [90, 277]
      - [70, 277]
    - type: goalpost
      in_image: true
      vector:
      - [332, 0]
      - [352, 0]
      - [352, 202]
      - [332, 202]
  0109.jpg:
    width: 640
    height: 480
    id: 4
    metadata: {}
    annotations:
    - type: ball
      in_image: true
      vector:
      - [427, 328]
      - [492, 393]
  0136.jpg:
    width: 640
    height: 480
    id: 5
    metadata: {}
    annotations:
    - type: ball
      in_image: true
      vector:
      - [95, 225]
      - [145, 275]
    - type: goalpost
      in_image: true
      vector:
      - [158, 0]
      - [182, 0]
      - [182, 209]
      - [158, 209]
  0158.jpg:
    width: 640
    height: 480
    id: 6
    metadata: {}
    annotations:
    - {type: ball, in_image: false}
  0172.jpg:
    width: 640
    height: 480
    id: 7
    metadata: {}
    annotations:
    - type: ball
      in_image: true
      vector:
      - [603, 225]
      - [640, 277]
    - {type: goalpost, in_image: false}
  0185.jpg:
    width: 640
    height: 480
    id: 8
    metadata: {}
    annotations:
    - type: ball
      in_image: true
      vector:
      - [608, 226]
      - [640, 278]
    - {type: goalpost, in_image: false}
  0198.jpg:
    width: 640
    height: 480
    id: 9
    metadata: {}
    annotations:
    - type: ball
      in_image: true
      vector:
      - [603, 225]
      - [640, 278]
    - {type: goalpost, in_image: false}
  0212.jpg:
    width: 640
    height: 480
    id: 10
    metadata: {}
    annotations:
    - type: ball
      in_image: true
      vector:
      - [574, 206]
      - [617, 255]
    - {type: goalpost, in_image: false}
  0224.jpg:
    width: 640
    height: 480
    id: 11
    metadata: {}
    annotations:
    - type: ball
      in_image: true
      vector:
      - [605, 225]
      - [640, 278]
    - {type: goalpost, in_image: false}
  0235.jpg:
    width: 640
    height: 480
    id: 12
    metadata: {}
    annotations:
    - {type: ball, in_image: false}
    - type: goalpost
      in_image: true
      vector:
      - [118, 0]
      - [156, 0]
      - [156, 358]
      - [118, 358]
    - type: goalpost
      in_image: true
      vector:
      - [487, 0]
      - [524, 0]
      - [524, 355]
      - [487, 355]
  0249.jpg:
    width: 640
    height: 480
    id: 13
    metadata: {}
    annotations:
    - type: goalpost
      in_image: true
      vector:
      - [345, 114]
      - [366, 114]
      - [366, 296]
      - [345, 296]
  0264.jpg:
    width: 640
    height: 480
    id: 14
    metadata: {}
    annotations:
    - {type: goalpost, in_image: false}
  0280.jpg:
    width: 640
    height: 480
    id: 15
    metadata: {}
    annotations:
    - type: goalpost
      in_image: true
      vector:
      - [104, 80]
      - [126, 80]
      - [126, 254]
      - [104, 254]
    - type: goalpost
      in_image: true
      vector:
      - [447, 100]
      - [469, 100]
      - [469, 271]
      - [447, 271]
  0295.jpg:
    width: 640
    height: 480
    id: 16
    metadata: {}
    annotations:
    - type: goalpost
      in_image: true
      vector:
      - [108, 70]
      - [128, 70]
      - [128, 250]
      - [108, 250]
    - type: goalpost
      in_image: true
      vector:
      - [447, 90]
      - [469, 90]
      - [469, 268]
      - [447, 268]
  0310.jpg:
    width: 640
    height: 480
    id: 17
    metadata: {}
    annotations:
    - type: goalpost
      in_image: true
      vector:
      - [80, 0]
      - [105, 0]
      - [105, 143]
      - [80, 143]
  0322.jpg:
    width: 640
    height: 480
    id: 18
    metadata: {}
    annotations:
    - type: goalpost
      in_image: true
      vector:
      - [136, 20]
      - [156, 20]
      - [156, 186]
      - [136, 186]
  0580.jpg:
    width: 640
    height: 480
    id: 19
    metadata: {}
    annotations:
    - type: ball
      in_image: true
      vector:
      - [322, 340]
      - [372, 385]
  0590.jpg:
    width: 640
    height: 480
    id: 20
    metadata: {}
    annotations:
    - type: ball
      in_image: true
      vector:
      - [345, 309]
      - [389, 365]
  0601.jpg:
    width: 640
    height: 480
    id: 21
    metadata: {}
    annotations:
    - type: ball
      in_image: true
      vector:
      - [227, 377]
      - [270, 432]
    - type: goalpost
      in_image: true
      vector:
      - [150, 10]
      - [166, 10]
      - [166, 332]
      - [150, 332]
    - type: goalpost
      in_image: true
      vector:
      - [491, 10]
      - [507, 10]
      - [507, 330]
      - [491, 330]
  0611.jpg:
    width: 640
    height: 480
    id: 22
    metadata: {}
    annotations:
    - type: ball
      in_image: true
      vector:
      - [211, 374]
      - [260, 438]
    - type: goalpost
      in_image: true
      vector:
      - [137, 10]
      - [151, 10]
      - [151, 321]
      - [137, 321]
    - type: goalpost
      in_image: true
      vector:
      - [480, 10]
      - [496, 10]
      - [496, 326]
      - [480, 326]
  0622.jpg:
    width: 640
    height: 480
    id: 23
    metadata: {}
    annotations:
    - type: ball
      in_image: true
      vector:
      - [253, 372]
      - [301, 443]
    - type: goalpost
      in_image: true
      vector:
      - [144, 10]
      - [159, 10]
      - [159, 306]
      - [144, 306]
    - type: goalpost
      in_image: true
      vector:
      - [484, 10]
      - [499, 10]
      - [499, 306]
      - [484, 306]
  0630.jpg:
    width: 640
    height: 480
    id: 24
    metadata: {}
    annotations:
    - type: ball
      in_image: true
      vector:
      - [232, 425]
      - [288, 480]
    - type: goalpost
      in_image: true
      vector:
      - [140, 10]
      - [158, 10]
      - [158, 326]
      - [140, 326]
    - type: goalpost
      in_image: true
      vector:
      - [482, 10]
      - [499, 10]
      - [499, 331]
      - [482, 331]
  0636.jpg:
    width: 640
    height: 480
    id: 25
    metadata: {}
    annotations:
    - {type: ball, in_image: false}
    - {type: goalpost, in_image: false}
  0641.jpg:
    width: 640
    height: 480
    id: 26
    metadata: {}
    annotations:
    - {type: ball, in_image: false}
    - {type: goalpost, in_image: false}
  0646.jpg:
    width: 640
    height: 480
    id: 27
    metadata: {}
    annotations:
    - {type: ball, in_image: false}
    - {type: goalpost, in_image: false}
  0651.jpg:
    width: 640
    height: 480
    id: 28
    metadata: {}
    annotations:
    - {type: ball, in_image: false}
    - {type: goalpost, in_image: false}
  0656.jpg:
    width: 640
    height: 480
    id: 29
    metadata: {}
    annotations:
    - {type: ball, in_image: false}
    - {type: goalpost, in_image: false}
  0660.jpg:
    width: 640
    height: 480
    id: 30
    metadata: {}
    annotations:
    - {type: ball, in_image: false}
    - {type: goalpost, in_image: false}
  0676.jpg:
    width: 640
    height: 480
    id: 31
    metadata: {}
    annotations:
    - {type: ball, in_image: false}
  0689.jpg:
    width: 640
    height: 480
    id: 32
    metadata: {}
    annotations:
    - {type: ball, in_image: false}
  0703.jpg:
    width: 640
    height: 480
    id: 33
    metadata: {}
    annotations:
    - {type: ball, in_image: false}
    - type: goalpost
      in_image: true
      vector:
      - [168, 155]
      - [188, 155]
      - [188, 340]
      - [168, 340]
    - type: goalpost
      in_image: true
      vector:
      - [490, 118]
      - [502, 118]
      - [502, 232]
      - [490, 232]
  0717.jpg:
    width: 640
    height: 480
    id: 34
    metadata: {}
    annotations:
    - {type: ball, in_image: false}
    - type: goalpost
      in_image: true
      vector:
      - [168, 195]
      - [190, 195]
      - [190, 342]
      - [168, 342]
    - type: goalpost
      in_image: true
      vector:
      - [493, 118]
      - [506, 118]
      - [506, 233]
      - [493, 233]
  0730.jpg:
    width: 640
    height: 480
    id: 35
    metadata: {}
    annotations:
    - {type: ball, in_image: false}
    - type: goalpost
      in_image: true
      vector:
      - [172, 155]
      - [189, 155]
      - [189, 340]
      - [172, 340]
    - type: goalpost
      in_image: true
      vector:
      - [496, 118]
      - [509, 118]
      - [509, 233]
      - [496, 233]
  0741.jpg:
    width: 640
    height: 480
    id: 36
    metadata: {}
    annotations:
    - {type: ball, in_image: false}
    - type: goalpost
      in_image: true
      vector:
      - [160, 155]
      - [181, 155]
      - [181, 341]
      - [160, 341]
    - type: goalpost
      in_image: true
      vector:
      - [494, 118]
      - [507, 118]
      - [507, 233]
      - [494, 233]
  1075.jpg:
    width: 640
    height: 480
    id: 37
    metadata: {}
    annotations:
    - {type: ball, in_image: false}
    - {type: goalpost, in_image: false}
  1079.jpg:
    width: 640
    height: 480
    id: 38
    metadata: {}
    annotations:
    - {type: ball, in_image: false}
    - {type: goalpost, in_image: false}
  1084.jpg:
    width: 640
    height: 480
    id: 39
    metadata: {}
    annotations:
    - {type: ball, in_image: false}
    - {type: goalpost, in_image: false}
  1089.jpg:
    width: 640
    height: 480
    id: 40
    metadata: {}
    annotations:
    - {type: ball, in_image: false}
    - {type: goalpost, in_image: false}
  1093.jpg:
    width: 640
    height: 480
    id: 41
    metadata: {}
    annotations:
    - {type: ball, in_image: false}
    - {type: goalpost, in_image: false}
  1096.jpg:
    width: 640
    height: 480
    id: 42
    metadata: {}
    annotations:
    - {type: ball, in_image: false}
    - {type: goalpost, in_image: false}
  1101.jpg:
    width: 640
    height: 480
    id: 43
    metadata: {}
    annotations:
    - {type: ball, in_image: false}
    - {type: goalpost, in_image: false}
  1105.jpg:
    width: 640
    height: 480
    id: 44
    metadata: {}
    annotations:
    - {type: ball, in_image: false}
    - {type: goalpost, in_image: false}
  1110.jpg:
    width: 640
    height: 480
    id: 45
    metadata: {}
    annotations:
    - {type: ball, in_image: false}
    - {type: goalpost, in_image: false}
  1114.jpg:
    width: 640
    height: 480
    id: 46
    metadata: {}
    annotations:
    - {type: ball, in_image: false}
    - {type: goalpost, in_image: false}
  1118.jpg:
    width: 640
    height: 480
    id: 47
    metadata: {}
    annotations:
    - {type: ball, in_image: false}
    - {type: goalpost, in_image: false}
  1121.jpg:
    width: 640
    height: 480
    id: 48
    metadata: {}
    annotations:
    - {type: ball, in_image: false}
    - {type: goalpost, in_image: false}
  1126.jpg:
    width: 640
    height: 480
    id: 49
    metadata: {}
    annotations:
    - {type: ball, in_image: false}
    - {type: goalpost, in_image: false}
  1130.jpg:
    width: 640
    height: 480
    id: 50
    metadata: {}
    annotations:
    - {type: ball, in_image: false}
    - {type: goalpost, in_image: false}
  1304.jpg:
    width: 640
    height: 480
    id: 51
    metadata: {}
    annotations:
    - type: ball
      in_image: true
      vector:
      - [352, 230]
      - [370, 250]
    - {type: goalpost, in_image: false}
  1308.jpg:
    width: 640
    height: 480
    id: 52
    metadata: {}
    annotations:
    - type: ball
      in_image: true
      vector:
      - [209, 263]
      - [235, 293]
    - {type: goalpost, in_image: false}
  1312.jpg:
    width: 640
    height: 480
    id: 53
    metadata: {}
    annotations:
    - type: ball
      in_image: true
      vector:
      - [215, 262]
      - [237, 282]
    - {type: goalpost, in_image: false}
  1315.jpg:
    width: 640
    height: 480
    id: 54
    metadata: {}
    annotations:
    - {type: ball, in_image: false}
    - type: goalpost
      in_image: true
      vector:
      - [140, 110]
      - [147, 110]
      - [147, 225]
      - [140, 225]
    - type: goalpost
      in_image: true
      vector:
      - [263, 110]
      - [269, 110]
      - [269, 222]
      - [263, 222]
  1320.jpg:
    width: 640
    height: 480
    id: 55
    metadata: {}
    annotations:
    - {type: ball, in_image: false}
    - type: goalpost
      in_image: true
      vector:
      - [165, 120]
      - [172, 120]
      - [172, 227]
      - [165, 227]
    - type: goalpost
      in_image: true
      vector:
      - [286, 120]
      - [294, 120]
      - [294, 230]
      - [286, 230]
  1324.jpg:
    width: 640
    height: 480
    id: 56
    metadata: {}
    annotations:
    - {type: ball, in_image: false}
  1329.jpg:
    width: 640
    height: 480
    id: 57
    metadata: {}
    annotations:
    - type: ball
      in_image: true
      vector:
      - [312, 400]
      - [332, 421]
    - {type: goalpost, in_image: false}
  1333.jpg:
    width: 640
    height: 480
    id: 58
    metadata: {}
    annotations:
    - type: ball
      in_image: true
      vector:
      - [352, 387]
      - [375, 413]
    - {type: goalpost, in_image: false}
  1337.jpg:
    width: 640
    height: 480
    id: 59
    metadata: {}
    annotations:
    - type: ball
      in_image: true
      vector:
      - [327, 425]
      - [358, 462]
    - {type: goalpost, in_image: false}
  1340.jpg:
    width: 640
    height: 480
    id: 60
    metadata: {}
    annotations:
    - type: ball
      in_image: true
      vector:
      - [516, 375]
      - [545, 403]
    - {type: goalpost, in_image: false}
  1345.jpg:
    width: 640
    height: 480
    id: 61
    metadata: {}
    annotations:
    - type: ball
      in_image: true
      vector:
      - [319, 321]
      - [338, 339]
    - {type: goalpost, in_image: false}
  1349.jpg:
    width: 640
    height: 480
    id: 62
    metadata: {}
    annotations:
    - type: ball
      in_image: true
      vector:
      - [347, 344]
      - [373, 370]
    - {type: goalpost, in_image: false}
  1354.jpg:
    width: 640
    height: 480
    id: 63
    metadata: {}
    annotations:
    - type: ball
      in_image: true
      vector:
      - [309, 348]
      - [330, 378]
    - {type: goalpost, in_image: false}
  1358.jpg:
    width: 640
    height: 480
    id: 64
    metadata: {}
    annotations:
    - type: ball
      in_image: true
      vector:
      - [278, 346]
      - [302, 377]
    - {type: goalpost, in_image: false}
  1362.jpg:
    width: 640
    height: 480
    id: 65
    metadata: {}
    annotations:
    - {type: ball, in_image: false}
    - {type: goalpost, in_image: false}
  1365.jpg:
    width: 640
    height: 480
    id: 66
    metadata: {}
    annotations:
    - type: ball
      in_image: true
      vector:
      - [402, 247]
      - [420, 270]
    - type: goalpost
      in_image: true
      vector:
      - [316, 80]
      - [323, 80]
      - [323, 235]
      - [316, 235]
    - type: goalpost
      in_image: true
      vector:
      - [441, 80]
      - [450, 80]
      - [450, 272]
      - [441, 272]
  1370.jpg:
    width: 640
    height: 480
    id: 67
    metadata: {}
    annotations:
    - type: goalpost
      in_image: true
      vector:
      - [205, 120]
      - [212, 120]
      - [212, 282]
      - [205, 282]
    - type: goalpost
      in_image: true
      vector:
      - [340, 120]
      - [349, 120]
      - [349, 307]
      - [340, 307]
  1374.jpg:
    width: 640
    height: 480
    id: 68
    metadata: {}
    annotations:
    - type: ball
      in_image: true
      vector:
      - [263, 367]
      - [286, 396]
    - {type: goalpost, in_image: false}
  1379.jpg:
    width: 640
    height: 480
    id: 69
    metadata: {}
    annotations:
    - type: ball
      in_image: true
      vector:
      - [352, 380]
      - [371, 410]
    - {type: goalpost, in_image: false}
  1383.jpg:
    width: 640
    height: 480
    id: 70
    metadata: {}
    annotations:
    - {type: ball, in_image: false}
    - {type: goalpost, in_image: false}
  1387.jpg:
    width: 640
    height: 480
    id: 71
    metadata: {}
    annotations:
    - type: ball
      in_image: true
      vector:
      - [526, 289]
      - [543, 310]
  1390.jpg:
    width: 640
    height: 480
    id: 72
    metadata: {}
    annotations:
    - type: goalpost
      in_image: true
      vector:
      - [441, 130]
      - [452, 130]
      - [452, 317]
      - [441, 317]
  1395.jpg:
    width: 640
    height: 480
    id: 73
    metadata: {}
    annotations:
    - {type: goalpost, in_image: false}
  1399.jpg:
    width: 640
    height: 480
    id: 74
    metadata: {}
    annotations:
    - type: ball
      in_image: true
      vector:
      - [294, 370]
      - [313, 393]
    - {type: goalpost, in_image: false}
  1404.jpg:
    width: 640
    height: 480
    id: 75
    metadata: {}
    annotations:
    - type: ball
      in_image: true
      vector:
      - [294, 342]
      - [310, 358]
    - {type: goalpost, in_image: false}
  1408.jpg:
    width: 640
    height: 480
    id: 76
    metadata: {}
    annotations:
    - type: ball
      in_image: true
      vector:
      - [160, 300]
      - [178, 322]
    - {type: goalpost, in_image: false}
  1412.jpg:
    width: 640
    height: 480
    id: 77
    metadata: {}
    annotations:
    - type: ball
      in_image: true
      vector:
      - [379, 326]
      - [398, 348]
    - type: goalpost
      in_image: true
      vector:
      - [447, 130]
      - [455, 130]
      - [455, 317]
      - [447, 317]
    - type: goalpost
      in_image: true
      vector:
      - [584, 130]
      - [593, 130]
      - [593, 370]
      - [584, 370]
  1567.jpg:
    width: 640
    height: 480
    id: 78
    metadata: {}
    annotations:
    - type: ball
      in_image: true
      vector:
      - [224, 227]
      - [246, 252]
    - {type: goalpost, in_image: false}
  1572.jpg:
    width: 640
    height: 480
    id: 79
    metadata: {}
    annotations:
    - type: ball
      in_image: true
      vector:
      - [298, 260]
      - [320, 287]
    - {type: goalpost, in_image: false}
  1576.jpg:
    width: 640
    height: 480
    id: 80
    metadata: {}
    annotations:
    - type: ball
      in_image: true
      vector:
      - [157, 300]
      - [178, 325]
    - {type: goalpost, in_image: false}
  1581.jpg:
    width: 640
    height: 480
    id: 81
    metadata: {}
    annotations:
    - {type: goalpost, in_image: false}
  1585.jpg:
    width: 640
    height: 480
    id: 82
    metadata: {}
    annotations:
    - type: ball
      in_image: true
      vector:
      - [442, 160]
      - [464, 197]
    - {type: goalpost, in_image: false}
  1589.jpg:
    width: 640
    height: 480
    id: 83
    metadata: {}
    annotations:
    - type: ball
      in_image: true
      vector:
      - [301, 339]
      - [322, 363]
    - {type: goalpost, in_image: false}
  1592.jpg:
    width: 640
    height: 480
    id: 84
    metadata: {}
    annotations:
    - type: ball
      in_image: true
      vector:
      - [311, 332]
      - [336, 358]
  1597.jpg:
    width: 640
    height: 480
    id: 85
    metadata: {}
    annotations:
    - {type: ball, in_image: false}
  1601.jpg:
    width: 640
    height: 480
    id: 86
    metadata: {}
    annotations:
    - type: ball
      in_image: true
      vector:
      - [582, 374]
      - [608, 402]
    - type: goalpost
      in_image: true
      vector:
      - [103, 190]
      - [111, 190]
      - [111, 347]
      - [103, 347]
    - type: goalpost
      in_image: true
      vector:
      - [251, 190]
      - [258, 190]
      - [258, 327]
      - [251, 327]
  1606.jpg:
    width: 640
    height: 480
    id: 87
    metadata: {}
    annotations:
    - type: ball
      in_image: true
      vector:
      - [417, 351]
      - [437, 372]
  1610.jpg:
    width: 640
    height: 480
    id: 88
    metadata: {}
    annotations:
    - type: ball
      in_image: true
      vector:
      - [540, 371]
      - [565, 398]
    - {type: goalpost, in_image: false}
  1617.jpg:
    width: 640
    height: 480
    id: 89
    metadata: {}
    annotations:
    - type: ball
      in_image: true
      vector:
      - [582, 292]
      - [620, 358]
    - {type: goalpost, in_image: false}
  1622.jpg:
    width: 640
    height: 480
    id: 90
    metadata: {}
    annotations:
    - type: ball
      in_image: true
      vector:
      - [435, 367]
      - [454, 396]
  1626.jpg:
    width: 640
    height: 480
    id: 91
    metadata: {}
    annotations:
    - type: ball
      in_image: true
      vector:
      - [360, 395]
      - [376, 413]
  1631.jpg:
    width: 640
    height: 480
    id: 92
    metadata: {}
    annotations:
    - type: ball
      in_image: true
      vector:
      - [321, 320]
      - [338, 337]
  1635.jpg:
    width: 640
    height: 480
    id: 93
    metadata: {}
    annotations:
    - type: ball
      in_image: true
      vector:
      - [299, 330]
      - [315, 350]
    - {type: goalpost, in_image: false}
  1639.jpg:
    width: 640
    height: 480
    id: 94
    metadata: {}
    annotations:
    - type: ball
      in_image: true
      vector:
      - [203, 302]
      - [217, 320]
  1642.jpg:
    width: 640
    height: 480
    id: 95
    metadata: {}
    annotations:
    - type: ball
      in_image: true
      vector:
      - [427, 388]
      - [454, 417]
    - {type: goalpost, in_image: false}
  1647.jpg:
    width: 640
    height: 480
    id: 96
    metadata: {}
    annotations:
    - {type: ball, in_image: false}
    - {type: goalpost, in_image: false}
  1651.jpg:
    width: 640
    height: 480
    id: 97
    metadata: {}
    annotations:
    - type: ball
      in_image: true
      vector:
      - [536, 334]
      - [560, 363]
  1656.jpg:
    width: 640
    height: 480
    id: 98
    metadata: {}
    annotations:
    - type: ball
      in_image: true
      vector:
      - [354, 263]
      - [369, 282]
  1660.jpg:
    width: 640
    height: 480
    id: 99
    metadata: {}
    annotations:
    - type: ball
      in_image: true
      vector:
      - [415, 264]
      - [431, 285]
  1664.jpg:
    width: 640
    height: 480
    id: 100
    metadata: {}
    annotations:
    - type: ball
      in_image: true
      vector:
      - [525, 313]
      - [547, 342]
    - {type: goalpost, in_image: false}
  1667.jpg:
    width: 640
    height: 480
    id: 101
    metadata: {}
    annotations:
    - {type: ball, in_image: false}
  1670.jpg:
    width: 640
    height: 480
    id: 102
    metadata: {}
    annotations:
    - type: ball
      in_image: true
      vector:
      - [342, 214]
      - [368, 246]
    - {type: goalpost, in_image: false}
  1671.jpg:
    width: 640
    height: 480
    id: 103
    metadata: {}
    annotations:
    - type: ball
      in_image: true
      vector:
      - [620, 245]
      - [640, 272]
    - {type: goalpost, in_image: false}
  1673.jpg:
    width: 640
    height: 480
    id: 104
    metadata: {}
    annotations:
    - type: ball
      in_image: true
      vector:
      - [427, 309]
      - [451, 335]
  1674.jpg:
    width: 640
    height: 480
    id: 105
    metadata: {}
    annotations:
    - type: ball
      in_image: true
      vector:
      - [400, 344]
      - [424, 368]
  1675.jpg:
    width: 640
    height: 480
    id: 106
    metadata: {}
    annotations:
    - type: ball
      in_image: true
      vector:
      - [407, 352]
      - [428, 381]
  1676.jpg:
    width: 640
    height: 480
    id: 107
    metadata: {}
    annotations:
    - type: ball
      in_image: true
      vector:
      - [399, 357]
      - [424, 386]
  1686.jpg:
    width: 640
    height: 480
    id: 108
    metadata: {}
    annotations:
    - type: ball
      in_image: true
      vector:
      - [347, 398]
      - [378, 436]
  1696.jpg:
    width: 640
    height: 480
    id: 109
    metadata: {}
    annotations:
    - type: ball
      in_image: true
      vector:
      - [262, 353]
      - [295, 421]
  1707.jpg:
    width: 640
    height: 480
    id: 110
    metadata: {}
    annotations:
    - type: ball
      in_image: true
      vector:
      - [298, 293]
      - [322, 322]
  1717.jpg:
    width: 640
    height: 480
    id: 111
    metadata: {}
    annotations:
    - type: ball
      in_image: true
      vector:
      - [281, 381]
      - [308, 406]
    - type: goalpost
      in_image: true
      vector:
      - [341, 180]
      - [350, 180]
      - [350, 340]
      - [341, 340]
    - type: goalpost
      in_image: true
      vector:
      - [519, 180]
      - [528, 180]
      - [528, 360]
      - [519, 360]
  1727.jpg:
    width: 640
    height: 480
    id: 112
    metadata: {}
    annotations:
    - type: ball
      in_image: true
      vector:
      - [320, 328]
      - [382, 390]
  1735.jpg:
    width: 640
    height: 480
    id: 113
    metadata: {}
    annotations:
    - type: ball
      in_image: true
      vector:
      - [155, 306]
      - [178, 336]
    - type: goalpost
      in_image: true
      vector:
      - [213, 110]
      - [222, 110]
      - [222, 267]
      - [213, 267]
    - type: goalpost
      in_image: true
      vector:
      - [384, 110]
      - [393, 110]
      - [393, 280]
      - [384, 280]
  1821.jpg:
    width: 640
    height: 480
    id: 114
    metadata: {}
    annotations:
    - {type: ball, in_image: false}
    - {type: goalpost, in_image: false}
  1828.jpg:
    width: 640
    height: 480
    id: 115
    metadata: {}
    annotations:
    - type: ball
      in_image: true
      vector:
      - [298, 236]
      - [326, 274]
    - type: goalpost
      in_image: true
      vector:
      - [162, 40]
      - [174, 40]
      - [174, 116]
      - [162, 116]
    - type: goalpost
      in_image: true
      vector:
      - [324, 30]
      - [337, 30]
      - [337, 111]
      - [324, 111]
    - type: goalpost
      in_image: true
      vector:
      - [598, 0]
      - [640, 0]
      - [640, 453]
      - [598, 453]
  1835.jpg:
    width: 640
    height: 480
    id: 116
    metadata: {}
    annotations:
    - type: ball
      in_image: true
      vector:
      - [483, 218]
      - [516, 250]
  1842.jpg:
    width: 640
    height: 480
    id: 117
    metadata: {}
    annotations:
    - {type: ball, in_image: false}
    - {type: goalpost, in_image: false}
  1849.jpg:
    width: 640
    height: 480
    id: 118
    metadata: {}
    annotations:
    - type: ball
      in_image: true
      vector:
      - [373, 254]
      - [418, 304]
  1855.jpg:
    width: 640
    height: 480
    id: 119
    metadata: {}
    annotations:
    - type: ball
      in_image: true
      vector:
      - [236, 329]
      - [272, 386]
    - type: goalpost
      in_image: true
      vector:
      - [128, 120]
      - [150, 120]
      - [150, 234]
      - [128, 234]
    - type: goalpost
      in_image: true
      vector:
      - [590, 83]
      - [615, 83]
      - [615, 206]
      - [590, 206]
