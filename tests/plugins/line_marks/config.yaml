# A tiny model with the three built-in tasks and the plugin's line_marks, trained on synthetic
# scenes whose renderer labels the field marks (marks: true), overfitting 8 of them (a test of
# the plumbing, not a detector); validated on the same scenes.
model:
  planes: 32
  input: {height: 96, width: 128, test_short_side: 96}
tasks:
  ball_goal: {heatmap_loss: focal}
  field_lines: {}
  robot_pose: {multi_scale: false, keypoint_loss: focal}
  line_marks: {threshold: 0.2, weight: 4.0}
data:
  train:
    - {kind: synthetic, path: generate, options: {count: 8, seed: 21, width: 160, height: 120, marks: true}}
  val:
    - {kind: synthetic, path: generate, options: {count: 8, seed: 21, width: 160, height: 120, marks: true}}
  augment: {enabled: false}
train:
  epochs: 1000
  max_steps: 130
  batch_size: 4
  lr: 3.0e-3
  schedule: cosine
  warmup_steps: 10
  seed: 0
  val_every: 1000
  best_metric: line_marks.F1
  threads: 2
