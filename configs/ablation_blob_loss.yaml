# Equal-steps comparison of the blob-heatmap losses (README, model card): the shipped model's
# encoder and decoder with a fresh ball/goal-post/robot head, trained on the detection sources
# alone for 400 steps, then operating points chosen on validation for each loss (their maps
# differ in scale: sigmoid probabilities against regressed Gaussians) and `eval` on the same
# splits. One run per loss:
#   unified-net train --config configs/ablation_blob_loss.yaml --out runs/blob-focal
#   unified-net train --config configs/ablation_blob_loss.yaml --out runs/blob-mse --set tasks.ball_goal.heatmap_loss=mse
#   unified-net tune --checkpoint runs/blob-focal/last.pt --out runs/blob-focal/tuned.pt   (and mse)
#   unified-net eval --checkpoint runs/blob-focal/tuned.pt --source bonn_ball_robot       (and the other data.val names)
model:
  backbone: resnet18
  planes: 128
  input: {height: 192, width: 256, test_short_side: 288}
tasks:
  ball_goal: {classes: [ball, goalpost, robot], box_size: true, heatmap_loss: focal, threshold: 0.3}
data:
  train:
    - {kind: voc, path: ../../shared/data/bonn_ball_robot/train, name: bonn_ball_robot, split: train, weight: 0.40,
       options: {missing_xml: negative_all, labelled_classes: [ball, robot]}}
    # bonn_ball's frames without an XML are unlabelled (most show a ball): read from hand labels
    # (the README's ablation table was made before, with them as "no ball")
    - {kind: voc, path: ../../shared/data/bonn_ball/train, name: bonn_ball, split: train, weight: 0.16,
       options: {missing_xml: skip, labelled_classes: [ball]}}
    - {kind: torso21, path: labels/bonn_ball_noxml_train.yaml, images: ../../shared/data/bonn_ball/train, name: bonn_ball_noxml, weight: 0.04}
    - {kind: yolo, path: ../../shared/data/msl, name: msl, split: train, weight: 0.10,
       options: {class_map: {ball: ball, "goal post": goalpost, obstacle: null, human: null, parking: null}}}
    - {kind: yolo, path: ../../shared/data/yoeo_custom, name: yoeo_custom, split: all, weight: 0.02}
    - {kind: torso21, path: labels/bonn_seg_train_boxes.yaml, images: ../../shared/data/bonn_seg/image, name: bonn_seg_boxes, weight: 0.14}
    - {kind: torso21, path: labels/hrp_train_boxes.yaml, images: ../../shared/data/hrp/images, name: hrp_boxes, weight: 0.14}
  val:
    - {kind: voc, path: ../../shared/data/bonn_ball_robot/train, name: bonn_ball_robot, split: val,
       options: {missing_xml: negative_all, labelled_classes: [ball, robot]}}
    - {kind: voc, path: ../../shared/data/bonn_ball/train, name: bonn_ball, split: val,
       options: {missing_xml: skip, labelled_classes: [ball]}}
    - {kind: torso21, path: labels/bonn_ball_noxml_val.yaml, images: ../../shared/data/bonn_ball/train, name: bonn_ball_noxml}
    - {kind: torso21, path: labels/hrp_val_boxes.yaml, images: ../../shared/data/hrp/images, name: hrp_val_boxes}
    - {kind: torso21, path: labels/bonn_seg_val_boxes.yaml, images: ../../shared/data/bonn_seg/image, name: bonn_seg_boxes}
    - {kind: torso21, path: labels/frames_boxes.yaml, images: ../../shared/data/frames, name: frames_boxes}
  augment: {scale_reference: inference, whole_share: 0.35, flip: 0.5, scale: [0.6, 1.4], rotation: 15, translation: 0.1}
train:
  epochs: 100
  max_steps: 400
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
  init_fresh: [heads.ball_goal]
