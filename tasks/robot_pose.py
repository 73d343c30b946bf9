"""Multi-robot pose: 6 keypoints, limb heatmaps (or PAFs), multi-scale, the paper's loss.

Labels used: the sample's keypoints named by the `labels` option, default "keypoints"
(core.labels.Keypoints, matched to this task's keypoints by name) and Sample.valid (crowd
regions masked out).
Outputs: robot_pose.s4 (limbs + keypoints + background, stride 4), robot_pose.s2.
"""

from __future__ import annotations

import copy
from typing import Literal

import numpy as np
import torch
import torch.nn.functional as F
from pydantic import Field, field_validator

from heads.common import focal_loss, limb_channels, masked_mean, weighted_mse
from heads.meta import HeadMeta, MapSpec
from heads.pose import CpuPoseHead, PoseCodec, PoseHead, mirror_channels
from tasks.base import Task, TaskOptions
from tasks.tuning import choose_pose_options
from unified_net.core.labels import Keypoints, flip_order
from unified_net.core.results import RobotPoses
from unified_net.core.sample import Sample
from unified_net.core.vocab import KEYPOINT_NAMES, SKELETON
from unified_net.metrics import pct
from unified_net.metrics.coco_pose import METRICS, PoseEvaluator

# The decoding options that `tune` chooses on validation data and the metadata lists.
POSE_OPERATING_POINTS = ("peak_threshold", "limb_min_share", "limb_min_value", "limb_quantile", "peak_nms_kernel", "fuse_s2", "min_score")


class RobotPoseOptions(TaskOptions):
    labels: str = "keypoints"  # the Sample label (keypoints) the poses are read from
    multi_scale: bool = True  # False: the single-scale ablation (no stride-2 branch)
    limb_encoding: Literal["heatmap", "paf"] = "heatmap"
    sigma: float = Field(2.0, gt=0, allow_inf_nan=False)  # keypoint Gaussian sigma in output cells (both scales)
    limb_sigma: float = Field(8.0, gt=0, allow_inf_nan=False)  # limb Gaussian sigma in input pixels
    s2_planes: int | None = Field(None, gt=0)  # channels of the stride-2 branch; None = decoder planes
    # Keypoint maps: "mse" the paper's masked MSE (mean over cells); "weighted_mse" the same with
    # foreground cells weighted 1 + keypoint_foreground_weight * target; "focal" sigmoid maps and
    # CenterNet's penalty-reduced focal loss (per keypoint, normalised by the number of robots).
    keypoint_loss: Literal["mse", "weighted_mse", "focal"] = "mse"
    keypoint_foreground_weight: float = Field(10.0, ge=0, allow_inf_nan=False)
    # Limb maps: "mse" the mean over cells (the paper); "mse_per_mass" the sum over cells divided
    # by the target's mass (about one per robot limb), on the scale of the focal loss.
    limb_loss: Literal["mse", "mse_per_mass"] = "mse"
    limb_weight: float = Field(1.0, ge=0, allow_inf_nan=False)  # the limb term's weight inside the task loss
    peak_threshold: float = Field(0.1, ge=0, le=1)
    top_k: int = Field(10, ge=1)
    max_robots: int = Field(10, ge=1)
    limb_min_share: float = Field(0.8, ge=0, le=1)
    limb_min_value: float = Field(0.05, ge=0, allow_inf_nan=False)
    # A limb candidate's line score: None the mean of the limb map sampled along the line (the
    # paper); q in [0, 1] that quantile of the samples (a low one rejects lines that cross a gap).
    limb_quantile: float | None = Field(None, ge=0, le=1)
    peak_nms_kernel: int = Field(3, ge=1)  # keypoint peaks: NMS window in cells of the fused map (odd)
    # Decoding with multi_scale: True averages the stride-2 keypoint maps into the stride-4 ones
    # (the paper); False reads the stride-4 maps alone, on their grid, and `export` leaves the
    # network's stride-2 branch out of the ONNX graph (it feeds nothing else). `tune` chooses.
    fuse_s2: bool = True
    # Training only: the weight of a third keypoint term on the fused maps (the stride-4 maps
    # upsampled and averaged with the stride-2 ones, what decoding with fuse_s2 reads) against
    # the stride-2 targets, so the two scales are trained to agree where fused; 0 = off.
    fused_weight: float = Field(0.0, ge=0, allow_inf_nan=False)
    # Robots scored below this are not output. Evaluation decodes all of them for the AP (which
    # ranks by score) and reports precision/recall/F1 at this threshold; `tune` chooses it. The
    # default: within 1 F1 point of the best on validation for the run-4 and run-5 models (best
    # 0.25 and 0.15; at 0, half the output robots were false).
    min_score: float = Field(0.2, ge=0, le=1)

    @field_validator("peak_nms_kernel")
    @classmethod
    def _odd(cls, v: int) -> int:
        if v % 2 == 0:
            raise ValueError(f"must be odd (a window centred on the peak), got {v}")
        return v


class RobotPoseTask(Task):
    Options = RobotPoseOptions

    def __init__(self, name, options):
        super().__init__(name, options)
        o = self.opts
        self.codec = PoseCodec.from_meta(self.head_meta(), o.sigma, o.limb_sigma, o.limb_encoding, o.multi_scale, grouping=o)

    def build_head(self, in_channels, feature_channels, planes):
        o = self.opts
        meta = self.head_meta()
        return PoseHead(in_channels, feature_channels["stem"], len(meta.keypoints), len(meta.skeleton), o.limb_encoding, o.multi_scale, o.s2_planes or planes, sigmoid=o.keypoint_loss == "focal")

    def inference_head(self, head):
        """Without fuse_s2 the decoding reads the stride-4 maps alone: a copy of the head that
        skips its stride-2 branch (which feeds nothing else); export leaves it out of the graph."""
        if self.opts.fuse_s2 or not head.multi_scale:
            return None
        lean = copy.deepcopy(head)
        lean.multi_scale = False
        return lean

    def export_head(self, head):
        """The pose head with its fed-back concat padded to 16-channel multiples (heads.pose.CpuPoseHead)."""
        return CpuPoseHead(head)

    def encode(self, sample, hw):
        keypoints = keypoints_label(sample, self.opts.labels, self.codec.keypoints)
        t = self.codec.encode(keypoints, sample.valid, hw)
        t["weight"] = np.float32(1.0 if keypoints is not None else 0.0)
        return t

    def reads(self):
        return {self.opts.labels: None}

    def keypoint_terms(self, pred, target, mask):
        """(B, K + 1, h, w) keypoint + background maps -> (B,) loss: keypoints by the chosen
        loss, the background channel (training only, never decoded) always by MSE."""
        o, k = self.opts, target.shape[1] - 1
        if o.keypoint_loss == "focal":
            return focal_loss(pred[:, :k], target[:, :k], mask).mean(1) + self.codec.masked_mse(pred[:, k:], target[:, k:], mask)
        if o.keypoint_loss == "weighted_mse":
            return weighted_mse(pred, target, mask, o.keypoint_foreground_weight).mean(1)
        return self.codec.masked_mse(pred, target, mask)

    def limb_terms(self, pred, target, mask):
        """(B, L or 2L, h, w) limb maps -> (B,) loss."""
        if self.opts.limb_loss == "mse_per_mass":
            # |target|: PAF components are signed (a limb pointing left sums negative)
            return (mask * (pred - target) ** 2).sum((2, 3)).div(target.abs().sum((2, 3)).clamp(min=1.0)).mean(1)
        return self.codec.masked_mse(pred, target, mask)

    def loss(self, outputs, targets):
        w = targets["weight"]
        nl = limb_channels(self.opts.limb_encoding, len(SKELETON))
        s4 = outputs["s4"]
        losses = {
            "keypoints_s4": masked_mean(self.keypoint_terms(s4[:, nl:], targets["keypoints_s4"], targets["mask_s4"]), w),
            "limbs": self.opts.limb_weight * masked_mean(self.limb_terms(s4[:, :nl], targets["limbs"], targets["mask_s4"]), w),
        }
        if self.opts.multi_scale:
            losses["keypoints_s2"] = masked_mean(self.keypoint_terms(outputs["s2"], targets["keypoints_s2"], targets["mask_s2"]), w)
            if self.opts.fused_weight > 0:
                fused = fuse_keypoint_maps(s4[:, nl:], outputs["s2"])
                losses["keypoints_fused"] = self.opts.fused_weight * masked_mean(self.keypoint_terms(fused, targets["keypoints_s2"], targets["mask_s2"]), w)
        return losses

    def head_meta(self):
        o, k = self.opts, len(KEYPOINT_NAMES)
        flips = flip_order(KEYPOINT_NAMES)
        source, sign = mirror_channels(k, SKELETON, flips, o.limb_encoding)
        maps = [MapSpec("s4", limb_channels(o.limb_encoding, len(SKELETON)) + k + 1, mirror_source=source, mirror_sign=sign)]
        if o.multi_scale:
            source, sign = mirror_channels(k, SKELETON, flips, None)
            maps.append(MapSpec("s2", k + 1, stride=2, optional=True, mirror_source=source, mirror_sign=sign))
        points = tuple((name, getattr(o, name)) for name in POSE_OPERATING_POINTS)
        return HeadMeta(self.name, tuple(maps), keypoints=KEYPOINT_NAMES, skeleton=SKELETON, flip_order=flips, operating_points=points)

    def decode(self, maps, lb):
        decoded = self.codec.decode(maps, lb)
        return RobotPoses(tuple(r for r in decoded["robots"] if r.score >= self.opts.min_score), self.codec.skeleton)

    def evaluation_options(self):
        return self.opts.model_dump() | {"min_score": 0.0}  # the AP ranks all robots; the evaluator applies min_score

    def is_labelled(self, sample):
        return self.opts.labels in sample.labels

    def tune(self, evaluate, options):
        chosen, lines = choose_pose_options(evaluate, options)
        return chosen, [f"{self.name}: grouping thresholds (best AP) and robot min score (best F1): {chosen}", *lines]

    def evaluator(self):
        return KeypointEvaluator(self.name, self.codec.keypoints, self.opts.min_score, self.opts.labels, self.codec.skeleton)

    def report_lines(self, result):
        return [
            "robot pose (COCO keypoint AP, OKS sigma 0.4, maxDets 20):",
            "  " + " ".join(f"{m:>5}" for m in METRICS),
            "  " + " ".join(pct(result[m]) for m in METRICS),
            f"  robots scored >= {result.get('min_score', 0.0):.2f} (OKS >= 0.5): "
            + " ".join(f"{m} {pct(result.get(m)).strip()}" for m in ("precision", "recall", "F1")),
            f"  matched robots with a keypoint nearer a neighbour's: {pct(result.get('borrowing_robots')).strip()} % ({pct(result.get('borrowed_keypoints')).strip()} % of their keypoints)",
        ]

    def headline(self, result):
        return {} if result.get("AP") is None else {"pose AP": result["AP"]}


def fuse_keypoint_maps(s4: torch.Tensor, s2: torch.Tensor) -> torch.Tensor:
    """(B, C, h, w) stride-4 and (B, C, 2h, 2w) stride-2 maps -> their mean on the stride-2
    grid: the s4 maps upsampled bilinearly at cell centres with the border replicated, as
    heads.pose_grouping.fuse_maps does when decoding."""
    return 0.5 * F.interpolate(s4, size=s2.shape[2:], mode="bilinear", align_corners=False) + 0.5 * s2


def keypoints_label(sample: Sample, name: str, names: tuple[str, ...]) -> np.ndarray | None:
    """The sample's keypoint label `name` as (R, K, 3) in the order of `names` (matched by
    name); None where the sample does not carry it. ValueError naming the sample when the
    label is not keypoints or lacks one of `names`."""
    label = sample.labels.get(name)
    if label is None:
        return None
    where = f"sample {sample.source}/{sample.image_id}: label {name!r}"
    if not isinstance(label, Keypoints):
        raise ValueError(f"{where} holds {type(label).__name__}, not keypoints")
    if label.names == tuple(names):
        return label.xyv
    missing = [n for n in names if n not in label.names]
    if missing:
        raise ValueError(f"{where} has the keypoints {list(label.names)}, without {missing} that the task predicts")
    return label.xyv[:, [label.names.index(n) for n in names]]


class KeypointEvaluator:
    """COCO keypoint AP; crowd regions (valid == 0) are ignored regions of the ground truth."""

    def __init__(self, task: str, names: tuple[str, ...], min_score: float = 0.0, labels: str = "keypoints", skeleton=SKELETON):
        self.task, self.names, self.labels = task, tuple(names), labels
        self.metrics = PoseEvaluator(min_score, self.names, skeleton)

    def add(self, sample, frame, lb):
        keypoints = keypoints_label(sample, self.labels, self.names)
        if keypoints is None:
            return  # not labelled here
        crowd = None if sample.valid is None else (sample.valid == 0)
        self.metrics.add(sample.width, sample.height, keypoints, frame.results[self.task].robots, crowd)

    def result(self):
        return self.metrics.result()
