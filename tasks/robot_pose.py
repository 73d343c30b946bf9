"""Multi-robot pose: 6 keypoints, limb heatmaps (or PAFs), multi-scale, the paper's loss.

Labels used: Sample.keypoints (R, 6, 3) and Sample.valid (crowd regions masked out).
Outputs: robot_pose.s4 (limbs + keypoints + background, stride 4), robot_pose.s2.
"""

from __future__ import annotations

from typing import Literal

import numpy as np

from heads.pose import PoseCodec, PoseHead
from tasks.base import Task, TaskOptions
from heads.common import masked_mean
from unified_net.vocab import FLIP_ORDER, KEYPOINT_NAMES, SKELETON


class RobotPoseOptions(TaskOptions):
    multi_scale: bool = True  # False: the single-scale ablation (no stride-2 branch)
    limb_encoding: Literal["heatmap", "paf"] = "heatmap"
    sigma: float = 2.0  # keypoint Gaussian sigma in output cells (both scales)
    limb_sigma: float = 8.0  # limb Gaussian sigma in input pixels
    s2_planes: int | None = None  # channels of the stride-2 branch; None = decoder planes
    peak_threshold: float = 0.1
    top_k: int = 10
    max_robots: int = 10
    limb_min_share: float = 0.8
    limb_min_value: float = 0.05


class RobotPoseTask(Task):
    Options = RobotPoseOptions

    def __init__(self, name, options):
        super().__init__(name, options)
        o = self.opts
        self.codec = PoseCodec(len(KEYPOINT_NAMES), o.sigma, o.limb_sigma, o.limb_encoding, o.multi_scale)

    def build_head(self, in_channels, feature_channels, planes):
        o = self.opts
        return PoseHead(in_channels, feature_channels["stem"], len(KEYPOINT_NAMES), o.limb_encoding, o.multi_scale, o.s2_planes or planes)

    def encode(self, sample, hw):
        t = self.codec.encode(sample.keypoints, sample.valid, hw)
        t["weight"] = np.float32(1.0 if sample.keypoints is not None else 0.0)
        return t

    def loss(self, outputs, targets):
        w = targets["weight"]
        nl = self.codec.limb_maps(None, (4, 4)).shape[0]
        s4 = outputs["s4"]
        mse = self.codec.masked_mse
        losses = {
            "keypoints_s4": masked_mean(mse(s4[:, nl:], targets["keypoints_s4"], targets["mask_s4"]), w),
            "limbs": masked_mean(mse(s4[:, :nl], targets["limbs"], targets["mask_s4"]), w),
        }
        if self.opts.multi_scale:
            losses["keypoints_s2"] = masked_mean(mse(outputs["s2"], targets["keypoints_s2"], targets["mask_s2"]), w)
        return losses

    def metadata(self):
        return {"keypoints": list(KEYPOINT_NAMES), "skeleton": [list(l) for l in SKELETON], "flip_order": list(FLIP_ORDER)}
