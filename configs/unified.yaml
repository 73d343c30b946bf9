# The default unified model: ball/goal-post/robot detection, field/line segmentation and
# multi-robot pose on one ResNet-18, trained from scratch on the real data beside the
# checkout (../shared/data) mixed with synthetic scenes; each source supervises only the
# tasks it labels. Sized to train on 2 CPU cores in about two hours:
#   unified-net train --config configs/unified.yaml --out runs/unified   (add --resume to continue)
# The stride-2 pose branch runs at 64 channels (s2_planes) to keep CPU inference cheap.
model:
  backbone: resnet18
  planes: 128
  input: {height: 192, width: 256, test_short_side: 192}   # 640x480 -> 256x192
tasks:
  robot_pose: {multi_scale: true, limb_encoding: heatmap, s2_planes: 64, peak_threshold: 0.03}  # thresholds chosen on the validation split
  ball_goal: {weight: 10.0, classes: [ball, goalpost, robot], box_size: true, threshold: 0.2}
  field_lines: {}
data:
  train:
    - {kind: coco_keypoints, path: ../shared/data/hrp/robot_keypoints_train.json, name: hrp, split: train, weight: 0.33}
    - {kind: voc, path: ../shared/data/bonn_ball_robot/train, name: bonn_ball_robot, split: train, weight: 0.13,
       options: {missing_xml: negative_all, labelled_classes: [ball, robot]}}
    - {kind: voc, path: ../shared/data/bonn_ball/train, name: bonn_ball, split: train, weight: 0.08,
       options: {missing_xml: negative_ball, labelled_classes: [ball]}}
    - {kind: seg_masks, path: ../shared/data/bonn_seg, name: bonn_seg, split: train, weight: 0.09}
    - {kind: seg_masks, path: ../shared/data/bonn_seg_extra, name: bonn_seg_extra, split: all, weight: 0.02}
    - {kind: yolo, path: ../shared/data/msl, name: msl, split: train, weight: 0.05,
       options: {class_map: {ball: ball, "goal post": goalpost, obstacle: null, human: null, parking: null}}}
    - {kind: yolo, path: ../shared/data/yoeo_custom, name: yoeo_custom, split: all, weight: 0.01}
    - {kind: synthetic, path: generate, name: synthetic, weight: 0.29, options: {count: 1000, seed: 1, width: 640, height: 480}}
  val:
    - {kind: coco_keypoints, path: ../shared/data/hrp/robot_keypoints_train.json, name: hrp, split: val}
    - {kind: voc, path: ../shared/data/bonn_ball_robot/train, name: bonn_ball_robot, split: val,
       options: {missing_xml: negative_all, labelled_classes: [ball, robot]}}
    - {kind: voc, path: ../shared/data/bonn_ball/train, name: bonn_ball, split: val,
       options: {missing_xml: negative_ball, labelled_classes: [ball]}}
    - {kind: seg_masks, path: ../shared/data/bonn_seg, name: bonn_seg, split: val}
    - {kind: synthetic, path: generate, name: synthetic_val, options: {count: 100, seed: 7, width: 640, height: 480}}
  augment:
    flip: 0.5
    scale: [0.7, 1.4]
    rotation: 20
    translation: 0.2
train:
  epochs: 8
  batch_size: 16
  lr: 1.0e-3
  weight_decay: 1.0e-4
  schedule: cosine
  warmup_steps: 150
  seed: 0
  val_every: 2
  best_metric: loss
  checkpoint_every_steps: 25
  threads: 2
  grad_clip: 5.0
