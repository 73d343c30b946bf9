# Equal-steps comparison of the keypoint-map losses (README, model card): the shipped model's
# encoder and decoder with a fresh pose head, trained on HRP alone for 600 steps, then operating
# points chosen on HRP validation for each loss (`tune`: focal maps are sigmoid probabilities,
# MSE maps regressed Gaussians, so one threshold would favour one of them) and `eval` there.
# One run per loss:
#   unified-net train --config configs/ablation_keypoint_loss.yaml --out runs/kp-focal
#   unified-net train --config configs/ablation_keypoint_loss.yaml --out runs/kp-wmse --set tasks.robot_pose.keypoint_loss=weighted_mse
#   unified-net train --config configs/ablation_keypoint_loss.yaml --out runs/kp-mse --set tasks.robot_pose.keypoint_loss=mse
#   unified-net tune --checkpoint runs/kp-focal/last.pt --out runs/kp-focal/tuned.pt   (and the other two)
#   unified-net eval --checkpoint runs/kp-focal/tuned.pt --source hrp
model:
  backbone: resnet18
  planes: 128
  input: {height: 192, width: 256, test_short_side: 288}
tasks:
  robot_pose: {multi_scale: true, limb_encoding: heatmap, s2_planes: 64, keypoint_loss: focal, limb_loss: mse_per_mass, limb_weight: 3.0,
               peak_threshold: 0.1, peak_nms_kernel: 5}
data:
  train:
    - {kind: coco_keypoints, path: ../../shared/data/hrp/robot_keypoints_train.json, name: hrp, split: train}
  val:
    - {kind: coco_keypoints, path: ../../shared/data/hrp/robot_keypoints_train.json, name: hrp, split: val}
  augment: {scale_reference: inference, whole_share: 0.35, flip: 0.5, scale: [0.6, 1.4], rotation: 15, translation: 0.1}
train:
  epochs: 100
  max_steps: 600
  batch_size: 8
  lr: 1.0e-3
  weight_decay: 1.0e-4
  schedule: cosine
  warmup_steps: 30
  seed: 0
  val_every: 1000            # no validation during the run: tune and eval afterwards, the same for every loss
  checkpoint_every_steps: 50
  threads: 2
  grad_clip: 5.0
  bf16: auto
  init: ../unified_net/weights/unified.safetensors
  init_fresh: [heads.robot_pose]
