# Hand-labelled ball and goal-post boxes on 59 HumanoidRobotPose training images (3 per video of its
# training split, ../shared/data/hrp/images), in TORSO-21's format (kind torso21): real balls and
# posts from many teams' videos, labs and halls (some lab videos have the old blue/yellow posts;
# their red balls are left unlabelled). Robots come from the poses (the coco_keypoints source), so
# this file labels only ball and goalpost. A class without an entry in an image is unlabelled there
# (a post whose foot is out of view, an unclear far goal); in_image false means checked and absent.
# 34 balls, 23 goal posts.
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
  0080.jpg:
    width: 640
    height: 480
    id: 2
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
  0136.jpg:
    width: 640
    height: 480
    id: 3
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
  0172.jpg:
    width: 640
    height: 480
    id: 4
    metadata: {}
    annotations:
    - type: ball
      in_image: true
      vector:
      - [603, 225]
      - [640, 277]
    - {type: goalpost, in_image: false}
  0198.jpg:
    width: 640
    height: 480
    id: 5
    metadata: {}
    annotations:
    - type: ball
      in_image: true
      vector:
      - [603, 225]
      - [640, 278]
    - {type: goalpost, in_image: false}
  0224.jpg:
    width: 640
    height: 480
    id: 6
    metadata: {}
    annotations:
    - type: ball
      in_image: true
      vector:
      - [605, 225]
      - [640, 278]
    - {type: goalpost, in_image: false}
  0249.jpg:
    width: 640
    height: 480
    id: 7
    metadata: {}
    annotations:
    - type: goalpost
      in_image: true
      vector:
      - [345, 114]
      - [366, 114]
      - [366, 296]
      - [345, 296]
  0280.jpg:
    width: 640
    height: 480
    id: 8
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
  0310.jpg:
    width: 640
    height: 480
    id: 9
    metadata: {}
    annotations:
    - type: goalpost
      in_image: true
      vector:
      - [80, 0]
      - [105, 0]
      - [105, 143]
      - [80, 143]
  0580.jpg:
    width: 640
    height: 480
    id: 10
    metadata: {}
    annotations:
    - type: ball
      in_image: true
      vector:
      - [322, 340]
      - [372, 385]
  0601.jpg:
    width: 640
    height: 480
    id: 11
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
  0622.jpg:
    width: 640
    height: 480
    id: 12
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
  0636.jpg:
    width: 640
    height: 480
    id: 13
    metadata: {}
    annotations:
    - {type: ball, in_image: false}
    - {type: goalpost, in_image: false}
  0646.jpg:
    width: 640
    height: 480
    id: 14
    metadata: {}
    annotations:
    - {type: ball, in_image: false}
    - {type: goalpost, in_image: false}
  0656.jpg:
    width: 640
    height: 480
    id: 15
    metadata: {}
    annotations:
    - {type: ball, in_image: false}
    - {type: goalpost, in_image: false}
  0676.jpg:
    width: 640
    height: 480
    id: 16
    metadata: {}
    annotations:
    - {type: ball, in_image: false}
  0703.jpg:
    width: 640
    height: 480
    id: 17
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
  0730.jpg:
    width: 640
    height: 480
    id: 18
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
  1075.jpg:
    width: 640
    height: 480
    id: 19
    metadata: {}
    annotations:
    - {type: ball, in_image: false}
    - {type: goalpost, in_image: false}
  1084.jpg:
    width: 640
    height: 480
    id: 20
    metadata: {}
    annotations:
    - {type: ball, in_image: false}
    - {type: goalpost, in_image: false}
  1093.jpg:
    width: 640
    height: 480
    id: 21
    metadata: {}
    annotations:
    - {type: ball, in_image: false}
    - {type: goalpost, in_image: false}
  1101.jpg:
    width: 640
    height: 480
    id: 22
    metadata: {}
    annotations:
    - {type: ball, in_image: false}
    - {type: goalpost, in_image: false}
  1110.jpg:
    width: 640
    height: 480
    id: 23
    metadata: {}
    annotations:
    - {type: ball, in_image: false}
    - {type: goalpost, in_image: false}
  1118.jpg:
    width: 640
    height: 480
    id: 24
    metadata: {}
    annotations:
    - {type: ball, in_image: false}
    - {type: goalpost, in_image: false}
  1126.jpg:
    width: 640
    height: 480
    id: 25
    metadata: {}
    annotations:
    - {type: ball, in_image: false}
    - {type: goalpost, in_image: false}
  1304.jpg:
    width: 640
    height: 480
    id: 26
    metadata: {}
    annotations:
    - type: ball
      in_image: true
      vector:
      - [352, 230]
      - [370, 250]
    - {type: goalpost, in_image: false}
  1312.jpg:
    width: 640
    height: 480
    id: 27
    metadata: {}
    annotations:
    - type: ball
      in_image: true
      vector:
      - [215, 262]
      - [237, 282]
    - {type: goalpost, in_image: false}
  1320.jpg:
    width: 640
    height: 480
    id: 28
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
  1329.jpg:
    width: 640
    height: 480
    id: 29
    metadata: {}
    annotations:
    - type: ball
      in_image: true
      vector:
      - [312, 400]
      - [332, 421]
    - {type: goalpost, in_image: false}
  1337.jpg:
    width: 640
    height: 480
    id: 30
    metadata: {}
    annotations:
    - type: ball
      in_image: true
      vector:
      - [327, 425]
      - [358, 462]
    - {type: goalpost, in_image: false}
  1345.jpg:
    width: 640
    height: 480
    id: 31
    metadata: {}
    annotations:
    - type: ball
      in_image: true
      vector:
      - [319, 321]
      - [338, 339]
    - {type: goalpost, in_image: false}
  1354.jpg:
    width: 640
    height: 480
    id: 32
    metadata: {}
    annotations:
    - type: ball
      in_image: true
      vector:
      - [309, 348]
      - [330, 378]
    - {type: goalpost, in_image: false}
  1362.jpg:
    width: 640
    height: 480
    id: 33
    metadata: {}
    annotations:
    - {type: ball, in_image: false}
    - {type: goalpost, in_image: false}
  1370.jpg:
    width: 640
    height: 480
    id: 34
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
  1379.jpg:
    width: 640
    height: 480
    id: 35
    metadata: {}
    annotations:
    - type: ball
      in_image: true
      vector:
      - [352, 380]
      - [371, 410]
    - {type: goalpost, in_image: false}
  1387.jpg:
    width: 640
    height: 480
    id: 36
    metadata: {}
    annotations:
    - type: ball
      in_image: true
      vector:
      - [526, 289]
      - [543, 310]
  1395.jpg:
    width: 640
    height: 480
    id: 37
    metadata: {}
    annotations:
    - {type: goalpost, in_image: false}
  1404.jpg:
    width: 640
    height: 480
    id: 38
    metadata: {}
    annotations:
    - type: ball
      in_image: true
      vector:
      - [294, 342]
      - [310, 358]
    - {type: goalpost, in_image: false}
  1412.jpg:
    width: 640
    height: 480
    id: 39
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
  1572.jpg:
    width: 640
    height: 480
    id: 40
    metadata: {}
    annotations:
    - type: ball
      in_image: true
      vector:
      - [298, 260]
      - [320, 287]
    - {type: goalpost, in_image: false}
  1581.jpg:
    width: 640
    height: 480
    id: 41
    metadata: {}
    annotations:
    - {type: goalpost, in_image: false}
  1589.jpg:
    width: 640
    height: 480
    id: 42
    metadata: {}
    annotations:
    - type: ball
      in_image: true
      vector:
      - [301, 339]
      - [322, 363]
    - {type: goalpost, in_image: false}
  1597.jpg:
    width: 640
    height: 480
    id: 43
    metadata: {}
    annotations:
    - {type: ball, in_image: false}
  1606.jpg:
    width: 640
    height: 480
    id: 44
    metadata: {}
    annotations:
    - type: ball
      in_image: true
      vector:
      - [417, 351]
      - [437, 372]
  1622.jpg:
    width: 640
    height: 480
    id: 45
    metadata: {}
    annotations:
    - type: ball
      in_image: true
      vector:
      - [435, 367]
      - [454, 396]
  1631.jpg:
    width: 640
    height: 480
    id: 46
    metadata: {}
    annotations:
    - type: ball
      in_image: true
      vector:
      - [321, 320]
      - [338, 337]
  1639.jpg:
    width: 640
    height: 480
    id: 47
    metadata: {}
    annotations:
    - type: ball
      in_image: true
      vector:
      - [203, 302]
      - [217, 320]
  1647.jpg:
    width: 640
    height: 480
    id: 48
    metadata: {}
    annotations:
    - {type: ball, in_image: false}
    - {type: goalpost, in_image: false}
  1656.jpg:
    width: 640
    height: 480
    id: 49
    metadata: {}
    annotations:
    - type: ball
      in_image: true
      vector:
      - [354, 263]
      - [369, 282]
  1664.jpg:
    width: 640
    height: 480
    id: 50
    metadata: {}
    annotations:
    - type: ball
      in_image: true
      vector:
      - [525, 313]
      - [547, 342]
    - {type: goalpost, in_image: false}
  1670.jpg:
    width: 640
    height: 480
    id: 51
    metadata: {}
    annotations:
    - type: ball
      in_image: true
      vector:
      - [342, 214]
      - [368, 246]
    - {type: goalpost, in_image: false}
  1673.jpg:
    width: 640
    height: 480
    id: 52
    metadata: {}
    annotations:
    - type: ball
      in_image: true
      vector:
      - [427, 309]
      - [451, 335]
  1675.jpg:
    width: 640
    height: 480
    id: 53
    metadata: {}
    annotations:
    - type: ball
      in_image: true
      vector:
      - [407, 352]
      - [428, 381]
  1686.jpg:
    width: 640
    height: 480
    id: 54
    metadata: {}
    annotations:
    - type: ball
      in_image: true
      vector:
      - [347, 398]
      - [378, 436]
  1707.jpg:
    width: 640
    height: 480
    id: 55
    metadata: {}
    annotations:
    - type: ball
      in_image: true
      vector:
      - [298, 293]
      - [322, 322]
  1727.jpg:
    width: 640
    height: 480
    id: 56
    metadata: {}
    annotations:
    - type: ball
      in_image: true
      vector:
      - [320, 328]
      - [382, 390]
  1821.jpg:
    width: 640
    height: 480
    id: 57
    metadata: {}
    annotations:
    - {type: ball, in_image: false}
    - {type: goalpost, in_image: false}
  1835.jpg:
    width: 640
    height: 480
    id: 58
    metadata: {}
    annotations:
    - type: ball
      in_image: true
      vector:
      - [483, 218]
      - [516, 250]
  1849.jpg:
    width: 640
    height: 480
    id: 59
    metadata: {}
    annotations:
    - type: ball
      in_image: true
      vector:
      - [373, 254]
      - [418, 304]
