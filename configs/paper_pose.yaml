# The paper's PoseNet (Amini et al., RoboCup 2021): ResNet-18, multi-scale pose head,
# limb heatmaps, 384x384 training warps, AdamW 1e-4, batch 16, 200 epochs.
# 12.78 M parameters. Data paths point at the HumanoidRobotPose training split beside the
# checkout (relative to this file's folder, configs/); change them to where your copy lives.
model:
  backbone: resnet18
  planes: 128
  input: {height: 384, width: 384, test_short_side: 384}
tasks:
  robot_pose:
    multi_scale: true
    limb_encoding: heatmap
    sigma: 2.0
    limb_sigma: 8.0
data:
  train:
    - {kind: coco_keypoints, path: ../../shared/data/hrp/robot_keypoints_train.json, split: train}
  val:
    - {kind: coco_keypoints, path: ../../shared/data/hrp/robot_keypoints_train.json, split: val}
  augment:
    flip: 0.5
    scale: [0.5, 1.5]
    rotation: 40
    translation: 0.4
    brightness: 0.0   # the paper uses no colour jitter
    contrast: 0.0
    saturation: 0.0
    hue: 0.0
    blur: 0.0
    noise: 0.0
train:
  epochs: 200
  batch_size: 16
  lr: 1.0e-4
  weight_decay: 1.0e-4
  schedule: constant
  best_metric: robot_pose.AP
