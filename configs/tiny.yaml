# A small, fast model for tests and smoke runs: all three tasks on 128x128 inputs.
model:
  backbone: resnet18
  planes: 32
  input: {height: 128, width: 128, test_short_side: 128}
tasks:
  robot_pose: {multi_scale: true, s2_planes: 16}
  ball_goal: {weight: 10.0}
  field_lines: {}
data:
  train:
    - {kind: synthetic, path: generate, options: {count: 16, seed: 0, width: 320, height: 240}}
  augment: {enabled: false}
train:
  epochs: 2
  batch_size: 4
  lr: 1.0e-3
  weight_decay: 1.0e-4
  val_every: 1
  best_metric: loss
  threads: 2
