"""Ball / goal-post / robot detection as Gaussian blobs, with optional box-size regression.

Labels used: the sample's boxes (or points) named by the `labels` option, default "boxes"
(core.labels.Boxes: per class, unlabelled classes get zero weight, labelled classes without a
box are real negatives) and Sample.valid.
Outputs: ball_goal.heatmap (C, H/4, W/4), ball_goal.size (2, H/4, W/4).
"""

from __future__ import annotations

from typing import Literal

from pydantic import Field, field_validator

from heads.blob import BlobCodec, BlobHead
from heads.common import focal_loss, masked_mean
from heads.meta import HeadMeta, MapSpec
from tasks.base import Task, TaskOptions
from tasks.tuning import choose_blob_thresholds
from unified_net.core.labels import Boxes, Points
from unified_net.core.results import Detections
from unified_net.core.sample import Sample
from unified_net.core.vocab import DETECTION_CLASSES
from unified_net.metrics import pct
from unified_net.metrics.detection import DetectionEvaluator
from unified_net.metrics.plots import plot_detection_class

DEFAULT_THRESHOLD = 0.3  # a class missing from a per-class threshold dict
PLOT_FLOOR = 0.05  # eval --plots: the curves' lowest threshold
# Tracking: candidates down to this share of a class's threshold continue a track (ByteTrack's
# second association, Zhang et al. 2022); only detections at the operating point start one.
# The ball only: a small ball blurred by a camera pan drops below its threshold for frames
# (on a 10 s synthetic match ball MOTA 28.1 -> 43.9); robots' weak candidates cost more false
# robots than they recover (robot MOTA 73.9 -> 64.7 with them at 0.55).
TRACK_CANDIDATE_SHARE = {"ball": 0.55}


class BallGoalOptions(TaskOptions):
    classes: list[str] = Field(default_factory=lambda: list(DETECTION_CLASSES))
    labels: str = "boxes"  # the Sample label (boxes or points) the classes are read from
    sigma: dict[str, float] = Field(default_factory=lambda: {"ball": 2.0, "goalpost": 2.0, "robot": 3.0})  # output cells
    box_size: bool = True
    centre_anchored: list[str] = Field(default_factory=lambda: ["ball"])  # anchored at the box centre; the rest at the bottom centre
    size_weight: float = Field(0.1, ge=0, allow_inf_nan=False)
    # "mse": linear maps, the paper's loss; "focal": sigmoid maps, CenterNet's penalty-reduced
    # focal loss, which learns sparse blobs much faster.
    heatmap_loss: Literal["mse", "focal"] = "mse"
    threshold: float | dict[str, float] = 0.3  # one for all classes, or per class (operating points)
    nms_distance: float = Field(12.0, ge=0, allow_inf_nan=False)  # input pixels
    match_distance: float = Field(10.0, gt=0, allow_inf_nan=False)  # input pixels, evaluation

    @field_validator("threshold")
    @classmethod
    def _probability(cls, v):
        values = v.values() if isinstance(v, dict) else [v]
        if not all(0.0 <= t <= 1.0 for t in values):
            raise ValueError(f"blob thresholds must lie in [0, 1], got {v}")
        return v

    @field_validator("sigma")
    @classmethod
    def _positive_sigma(cls, v):
        if not all(s > 0 and s < float("inf") for s in v.values()):
            raise ValueError(f"sigmas must be positive, got {v}")
        return v

    @field_validator("classes")
    @classmethod
    def _named(cls, v):
        if not v or len(set(v)) != len(v) or not all(isinstance(c, str) and c for c in v):
            raise ValueError(f"classes must be distinct non-empty names, got {v}")
        return v


class BallGoalTask(Task):
    Options = BallGoalOptions

    def __init__(self, name, options):
        super().__init__(name, options)
        o = self.opts
        meta = self.head_meta()
        self.codec = BlobCodec.from_meta(meta, o.sigma, o.box_size, o.nms_distance)

    def thresholds(self) -> tuple[float, ...]:
        """The blob threshold of each class, in the order of `classes`."""
        t = self.opts.threshold
        return tuple(float(t.get(c, DEFAULT_THRESHOLD)) if isinstance(t, dict) else float(t) for c in self.opts.classes)

    def build_head(self, in_channels, feature_channels, planes):
        return BlobHead(in_channels, self.head_meta().map("heatmap").channels, self.opts.box_size, sigmoid=self.opts.heatmap_loss == "focal")

    def encode(self, sample, hw):
        boxes = boxes_label(sample, self.opts.labels)
        if boxes is None:
            return self.codec.encode(None, [], None, sample.valid, hw)
        return self.codec.encode(boxes.xyxy, boxes.classes, boxes.labelled, sample.valid, hw)

    def reads(self):
        return {self.opts.labels: frozenset(self.opts.classes)}

    def loss(self, outputs, targets):
        cw = targets["class_weight"]  # (B, C)
        mask = targets["mask"]
        if self.opts.heatmap_loss == "focal":
            per_class = focal_loss(outputs["heatmap"], targets["heatmap"], mask)  # (B, C)
        else:
            per_class = (mask * (outputs["heatmap"] - targets["heatmap"]) ** 2).mean((2, 3))
        losses = {"heatmap": masked_mean(per_class.flatten(), cw.flatten())}
        if self.opts.box_size:
            sm = targets["size_mask"]
            l1 = (sm * (outputs["size"] - targets["size"]).abs()).sum((1, 2, 3)) / (2 * sm.sum((1, 2, 3))).clamp(min=1.0)
            has = (sm.sum((1, 2, 3)) > 0).float()
            losses["size"] = self.opts.size_weight * masked_mean(l1, has)
        return losses

    def head_meta(self):
        o = self.opts
        maps = [MapSpec("heatmap", len(o.classes))] + ([MapSpec("size", 2, optional=True, length_channels=(0, 1))] if o.box_size else [])
        centred = tuple(c for c in o.classes if c in o.centre_anchored)
        return HeadMeta(self.name, tuple(maps), classes=tuple(o.classes), centre_anchored=centred, operating_points=(("threshold", self.thresholds()),))

    def decode(self, maps, lb):
        return Detections(self.codec.decode(maps, lb)["detections"])

    def is_labelled(self, sample):
        boxes = boxes_label(sample, self.opts.labels)
        return boxes is not None and any(c in boxes.labelled for c in self.opts.classes)

    def evaluator(self):
        return BlobEvaluator(self.name, self.opts.classes, self.opts.match_distance, self.opts.centre_anchored, self.opts.labels)

    def report_lines(self, result):
        return detection_report(result)

    def track_options(self):
        """Decoded down to TRACK_CANDIDATE_SHARE of the class's threshold (the ball's): weak
        candidates that the tracker keeps only where they continue a track."""
        return self.evaluation_options() | {"threshold": {c: t * TRACK_CANDIDATE_SHARE.get(c, 1.0) for c, t in zip(self.opts.classes, self.thresholds())}}

    def weak(self, item):
        """A detection below its class's operating point (decoded by track_options only)."""
        thresholds = dict(zip(self.opts.classes, self.thresholds()))
        return item.cls in thresholds and item.score < thresholds[item.cls]

    def plot_options(self):
        """Decoded down to PLOT_FLOOR, so the curves reach below the operating points."""
        return self.evaluation_options() | {"threshold": {c: min(PLOT_FLOOR, t) for c, t in zip(self.opts.classes, self.thresholds())}}

    def plot(self, evaluator, folder):
        """Per class: the precision-recall curve and F1 against the threshold (pr_/f1_<task>_<class>.png)."""
        m, files = evaluator.metrics, []
        for cls, threshold in zip(self.opts.classes, self.thresholds()):
            if m.num_gt[cls] or m.point_scores[cls]:
                files += plot_detection_class(m.point_scores[cls], m.point_matched[cls], m.num_gt[cls], f"{self.name}_{cls}", folder, current=threshold)
        return files

    def tune(self, evaluate, options):
        thresholds, lines = choose_blob_thresholds(evaluate, options)
        return {"threshold": thresholds}, [f"{self.name}: blob threshold per class (best F1)", *lines]

    def headline(self, result):
        out = {} if result.get("F1") is None else {"detection F1": result["F1"]}
        return out | {f"F1 {c}": m["F1"] for c, m in result.get("per_class", {}).items() if m.get("F1") is not None}


def boxes_label(sample: Sample, name: str) -> Boxes | None:
    """The sample's label `name` as boxes (points as zero-area boxes); None where the sample
    does not carry it; a label of another kind is a DataError-like ValueError naming it."""
    label = sample.labels.get(name)
    if label is None or isinstance(label, Boxes):
        return label
    if isinstance(label, Points):
        return label.as_boxes()
    raise ValueError(f"sample {sample.source}/{sample.image_id}: label {name!r} holds {type(label).__name__}, not boxes or points")


class BlobEvaluator:
    """Point-distance matches of one detection task's classes; the match distance is set in
    network-input pixels, so it is compared at the image's own scale. `labels`: the name of
    the sample label that holds the truth (boxes or points)."""

    def __init__(self, task: str, classes, match_distance: float, centre_anchored=(), labels: str = "boxes"):
        self.task = task  # the instance whose detections are scored
        self.labels = labels
        self.metrics = DetectionEvaluator(classes, centre_anchored)
        self.match_distance = match_distance

    def add(self, sample, frame, lb):
        truth = boxes_label(sample, self.labels)
        if truth is None:
            return  # not labelled here: nothing to score
        self.metrics.add(frame.results[self.task].items, truth.xyxy, list(truth.classes), truth.labelled, self.match_distance / lb.scale)

    def result(self):
        return self.metrics.result()


def detection_report(det: dict) -> list[str]:
    """A detection result -> the overall line and one line per class (percent)."""
    lines = [f"detection: precision {pct(det['precision'])}  recall {pct(det['recall'])}  F1 {pct(det['F1'])}  box AP50 {pct(det['box_AP50'])}"]
    for cls, m in det["per_class"].items():
        lines.append(f"  {cls:<9} precision {pct(m['precision'])}  recall {pct(m['recall'])}  F1 {pct(m['F1'])}  box AP50 {pct(m['box_AP50'])}  (tp {m['tp']}, fp {m['fp']}, fn {m['fn']})")
    return lines
