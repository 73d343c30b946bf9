# The default unified model: ball/goal-post/robot detection, field/line segmentation and
# multi-robot pose on one ResNet-18, trained on the real data beside the checkout
# (../shared/data) mixed with synthetic scenes; each source supervises only the tasks it labels.
# Paths are relative to this file's folder (configs/), so it runs from any working directory.
#   unified-net train --config configs/unified.yaml --out runs/unified   (add --resume to continue)
# Recipe for a 2-core CPU (see the README's model card):
# - 256x192 crops at the inference scale (640x480 -> 384x288, padded to the 384x320 network input;
#   scale jitter around it), so balls
#   and posts keep the size the model sees live, and a third of the samples letterboxed whole
#   (from step 1100 of the shipped run on: before, large robots were almost always cut);
# - focal loss on the blob and keypoint heatmaps (sigmoid maps), limb MSE per target mass;
# - started from the weights of the previous shipped model (train.init). Shipped model history:
#   run 1 (MSE, 1248 steps from scratch), run 2 (this recipe with limb_weight 1, HRP weight 0.36,
#   2186 steps from run 1, heatmap readouts fresh), run 3 (limb_weight 3 and more HRP
#   samples, since pose is the weakest task and its limb maps stayed faint; 2200 steps from run 2),
#   run 4 (this file: HRP share 0.50 and synthetic 0.15, lr 6e-4; stopped at 2203 of 2400 steps, from run 3).
#   Run 5, this recipe again from run 4 at lr 5e-4 (2381 steps), did not improve validation
#   (HRP pose AP 53.8 vs 55.3) and was not shipped. It replayed run 4's two epochs draw for draw (the same config and
#   seed), and the augmentation then repeated within an epoch (fixed since). A run that continues
#   from shipped weights should set a new train.seed, so that it does not replay the last one.
#   Run 6: this recipe from run 4's weights with fresh augmentations per draw, seed 6,
#   and 53 hand-labelled AdultSize frames (bonn_seg_boxes, share 0.04) and balls/posts on 59 HRP
#   frames (hrp_boxes, 0.03), both taken from synthetic (0.15 -> 0.10); 2400 steps. Pose AP on HRP
#   val flat (55.2), detection up on every real split (README model card).
#   Run 7 (shipped, this file): from run 6's weights, seed 7, since pose was the miss a larger HRP
#   share (0.58) and less synthetic (0.05), all 119 hrp_boxes frames, a lower peak lr (4e-4: the
#   seventh continuation) and 2600 steps: HRP val pose AP 60.5 -> 62.6 against run 6 re-tuned,
#   real detection splits up or level (README model card).
#   Run 8 (shipped, this file): run 7's recipe from run 7's weights, seed 8, 2400 steps; HRP val
#   pose AP 62.6 -> 64.2 (tune also chose the new limb_quantile 0.25), robots from poses F1
#   84.0 -> 86.4.
#   Run 9 (not shipped): run 8's recipe from run 8's weights, seed 9, 2400 steps: HRP val pose AP
#   64.2 -> 61.8, final validation loss 2.42 -> 2.49; more of the same steps stopped gaining. A
#   next run from run 8's weights should change the recipe (e.g. a lower peak lr) and use seed 10.
#   Run 10 (not shipped): from run 8's weights, lr 1.5e-4, 50 warm-up steps, seed 10, 1600 steps
#   (--set overrides): HRP val pose AP 64.2 -> 63.9, synthetic 41.3 -> 43.4, loss 2.42 as run 8;
#   no clear gain.
#   Run 11 (not shipped): from run 8's weights, bf16 autocast, batch 32, lr 3e-4, 50 warm-up steps,
#   seed 11, 1100 steps (--set overrides): HRP val pose AP 64.2 -> 62.3, loss 2.42 -> 2.52.
#   Run 12 (not shipped): run 8's recipe exactly (this file at a70174a, seed 12, 2400 steps) from run
#   8's weights in bf16 autocast: HRP val pose AP 64.2 -> 63.9, synthetic 41.3 -> 44.5, loss 2.42 ->
#   2.41, in 1.0 hours at 1.56 s per step (FP32: about 4.5 s here). bf16 costs no accuracy at an
#   equal recipe (run 9, the same recipe in FP32: 61.8), so bf16 is this file's default (auto: FP32
#   where the CPU has no bf16 units).
#   Run 13 (not shipped): PAF limbs (--set tasks.robot_pose.limb_encoding=paf), seed 13, stopped at
#   1196 of 1500 steps: HRP val pose AP 62.0.
#   Run 14 (not shipped): EMA of the weights (train.ema_decay 0.998), seed 14, re-spanned to 750
#   steps (FP32, the cores were shared): HRP val pose AP 54.2 EMA / 54.5 raw: EMA dropped. A next
#   run should set seed 15 and keep the full schedule.
#   Run 15 (shipped, this file): from run 8's weights (git history: unified.safetensors before
#   run 15), run 10's schedule (lr 1.5e-4, 50 warm-up steps, 1600 steps) with photometric
#   augmentation (gamma, white balance, dim halls, motion blur), seed 15, FP32 (no bf16 units on
#   that CPU), 1.8 hours: HRP val pose AP 64.2 -> 65.5; ball_goal thresholds re-tuned, pose
#   decoding kept (README model card). A next run from these weights should set seed 16.
#   Run 16 (not shipped): run 15's recipe again from run 15's weights, seed 16: HRP val pose AP
#   65.5 -> 62.9. A next run should change the recipe (not repeat it) and set seed 17.
#   Run 17 (not shipped): the stride-2 branch trained for the fused readout (--set
#   tasks.robot_pose.fused_weight=1.0 --set tasks.robot_pose.fuse_s2=true), seed 17: HRP val pose AP
#   62.2 at the shipped operating points, 63.2 fused. Run 18 should set seed 18: it is the first to
#   read bonn_ball's frames without an XML from their hand labels (they were taught as "no ball").
# The stride-2 pose branch runs at 64 channels (s2_planes) to keep CPU inference cheap.
model:
  backbone: resnet18
  planes: 128
  input: {height: 192, width: 256, test_short_side: 288}   # 640x480 -> 384x288 image in a 384x320 network input at inference
tasks:
  robot_pose: {multi_scale: true, limb_encoding: heatmap, s2_planes: 64, keypoint_loss: focal, limb_loss: mse_per_mass, limb_weight: 3.0, peak_threshold: 0.2,
               fuse_s2: false, peak_nms_kernel: 9, limb_quantile: 0.25}   # decoding as tune chose for run 8: stride-4 maps alone
  ball_goal: {weight: 1.0, classes: [ball, goalpost, robot], box_size: true, heatmap_loss: focal,
              threshold: {ball: 0.6, goalpost: 0.35, robot: 0.35}}   # as tune chose for run 15
  field_lines: {weight: 4.0}   # its cross-entropy is small beside the focal terms
data:
  train:
    - {kind: coco_keypoints, path: ../../shared/data/hrp/robot_keypoints_train.json, name: hrp, split: train, weight: 0.58,
       options: {robot_boxes: true}}
    - {kind: voc, path: ../../shared/data/bonn_ball_robot/train, name: bonn_ball_robot, split: train, weight: 0.11,
       options: {missing_xml: negative_all, labelled_classes: [ball, robot]}}
    # bonn_ball's frames without an XML are unlabelled, not "no ball" (most show one): left out here
    # and read from the hand labels below (configs/labels/bonn_ball_noxml_*.yaml; from run 18 on)
    - {kind: voc, path: ../../shared/data/bonn_ball/train, name: bonn_ball, split: train, weight: 0.04,
       options: {missing_xml: skip, labelled_classes: [ball]}}
    - {kind: torso21, path: labels/bonn_ball_noxml_train.yaml, images: ../../shared/data/bonn_ball/train, name: bonn_ball_noxml, weight: 0.01}
    - {kind: seg_masks, path: ../../shared/data/bonn_seg, name: bonn_seg, split: train, weight: 0.07}
    - {kind: seg_masks, path: ../../shared/data/bonn_seg_extra, name: bonn_seg_extra, split: all, weight: 0.02}
    - {kind: yolo, path: ../../shared/data/msl, name: msl, split: train, weight: 0.03,
       options: {class_map: {ball: ball, "goal post": goalpost, obstacle: null, human: null, parking: null}}}
    - {kind: yolo, path: ../../shared/data/yoeo_custom, name: yoeo_custom, split: all, weight: 0.01}
    # count sets the epoch length too (an epoch = the sum of the sources' sizes): about 1100 steps.
    # hand-labelled AdultSize frames (bonn_seg's images): real goal posts, robots beside people
    - {kind: torso21, path: labels/bonn_seg_train_boxes.yaml, images: ../../shared/data/bonn_seg/image, name: bonn_seg_boxes, weight: 0.04}
    # hand-labelled balls and goal posts on HumanoidRobotPose training frames (many teams and halls;
    # run 6 had the first 59 of the 119)
    - {kind: torso21, path: labels/hrp_train_boxes.yaml, images: ../../shared/data/hrp/images, name: hrp_boxes, weight: 0.04}
    - {kind: synthetic, path: generate, name: synthetic, weight: 0.05, options: {count: 16000, seed: 1, width: 640, height: 480}}
  val:
    - {kind: coco_keypoints, path: ../../shared/data/hrp/robot_keypoints_train.json, name: hrp, split: val, options: {robot_boxes: true}}
    - {kind: voc, path: ../../shared/data/bonn_ball_robot/train, name: bonn_ball_robot, split: val,
       options: {missing_xml: negative_all, labelled_classes: [ball, robot]}}
    - {kind: voc, path: ../../shared/data/bonn_ball/train, name: bonn_ball, split: val,
       options: {missing_xml: skip, labelled_classes: [ball]}}
    # the 19 frames of that image set without an XML, hand-labelled (17 balls, 2 frames without)
    - {kind: torso21, path: labels/bonn_ball_noxml_val.yaml, images: ../../shared/data/bonn_ball/train, name: bonn_ball_noxml}
    - {kind: seg_masks, path: ../../shared/data/bonn_seg, name: bonn_seg, split: val}
    # hand-labelled balls and goal posts on 16 of those HRP val frames (other halls' posts)
    - {kind: torso21, path: labels/hrp_val_boxes.yaml, images: ../../shared/data/hrp/images, name: hrp_val_boxes}
    # hand-labelled ball / goal-post / robot boxes on bonn_seg's val images (real AdultSize goal posts)
    - {kind: torso21, path: labels/bonn_seg_val_boxes.yaml, images: ../../shared/data/bonn_seg/image, name: bonn_seg_boxes}
    # the same on ../shared/data/frames: other teams' KidSize robots (9 frames)
    - {kind: torso21, path: labels/frames_boxes.yaml, images: ../../shared/data/frames, name: frames_boxes}
    - {kind: synthetic, path: generate, name: synthetic_val, options: {count: 100, seed: 7, width: 640, height: 480}}
  augment:
    scale_reference: inference
    whole_share: 0.35         # and a third of the samples whole (letterboxed): large robots uncut
    flip: 0.5
    scale: [0.6, 1.4]
    rotation: 15
    translation: 0.1
    gamma: 0.4              # run 15: photometric augmentation for other halls (README: augmentation)
    white_balance: 0.15
    darken: 0.2
    motion_blur: 0.15
train:
  epochs: 100               # the schedule is max_steps long: about 2.4 epochs of 1093 steps
  max_steps: 1600          # run 15 (and 10): 1600 from the previous shipped weights; run 8: 2400, run 7: 2600
  batch_size: 16
  lr: 1.5e-4                # run 15 (and 10); runs 7-9: 4e-4
  weight_decay: 1.0e-4
  schedule: cosine
  warmup_steps: 50
  seed: 18                  # the next run: a new seed, so that it does not replay earlier runs' draws (run 8: 8, runs 9-17: 9-17)
  val_every: 3               # validation once, at the end of the schedule (epoch 3 is never reached)
  best_metric: robot_pose.AP   # pose is the hardest target; all metrics are logged
  checkpoint_every_steps: 25
  threads: 2
  grad_clip: 5.0
  ema_decay: 0.0            # run 14: an EMA (0.998) matched the raw weights at the end of the cosine schedule (HRP val AP 54.2 vs 54.5)
  bf16: auto                # bfloat16 autocast where the CPU/GPU has bf16 units (2.2x per step on AVX-512 BF16; run 12)
  init: ../unified_net/weights/unified.safetensors
