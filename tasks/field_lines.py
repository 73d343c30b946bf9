"""Field / line segmentation: per-pixel classes background, field, lines (255 = ignore).

Labels used: Sample.seg (and Sample.valid). Output: field_lines.logits (K, H/4, W/4).
"""

from __future__ import annotations

import numpy as np
import torch
from pydantic import Field

from heads.common import masked_mean
from heads.meta import HeadMeta, MapSpec
from heads.segmentation import SegmentationCodec, SegmentationHead
from tasks.base import Task, TaskOptions
from unified_net.core.results import Segmentation
from unified_net.core.vocab import SEGMENTATION_CLASSES
from unified_net.metrics import pct
from unified_net.metrics.segmentation import ConfusionMatrix


class FieldLinesOptions(TaskOptions):
    classes: list[str] = Field(default_factory=lambda: list(SEGMENTATION_CLASSES))
    class_weights: list[float] | None = None  # cross-entropy weights per class


class FieldLinesTask(Task):
    Options = FieldLinesOptions

    def __init__(self, name, options):
        super().__init__(name, options)
        self.codec = SegmentationCodec(self.opts.classes)
        cw = self.opts.class_weights
        if cw is not None and len(cw) != len(self.opts.classes):
            raise ValueError(f"field_lines.class_weights has {len(cw)} values for {len(self.opts.classes)} classes")

    def build_head(self, in_channels, feature_channels, planes):
        return SegmentationHead(in_channels, self.head_meta().map("logits").channels)

    def encode(self, sample, hw):
        t = self.codec.encode(sample.seg, sample.valid, hw)
        t["weight"] = np.float32(1.0 if sample.seg is not None else 0.0)
        return t

    def loss(self, outputs, targets):
        cw = None if self.opts.class_weights is None else torch.tensor(self.opts.class_weights, device=outputs["logits"].device)
        per_sample = self.codec.per_sample_loss(outputs["logits"], targets["labels"], cw)
        return {"ce": masked_mean(per_sample, targets["weight"])}

    def head_meta(self):
        return HeadMeta(self.name, (MapSpec("logits", len(self.opts.classes)),), classes=tuple(self.opts.classes))

    def decode(self, maps, lb):
        decoded = self.codec.decode(maps, lb)
        return Segmentation(decoded["segmentation"], decoded["field_boundary"])

    def is_labelled(self, sample):
        return sample.seg is not None

    def evaluator(self):
        return SegmentationEvaluator(self.name, self.opts.classes)

    def report_lines(self, result):
        ious = "  ".join(f"{c} {pct(v)}" for c, v in result["IoU"].items())
        return [f"segmentation IoU: {ious}  mIoU {pct(result['mIoU'])}  pixel accuracy {pct(result['pixel_accuracy'])}"]

    def headline(self, result):
        return {f"IoU {c}": v for c, v in result.get("IoU", {}).items() if v is not None}


class SegmentationEvaluator:
    """Confusion over vocab ids (decoded maps hold vocab ids); reports the task's classes."""

    def __init__(self, task: str, classes):
        self.task = task
        self.classes = list(classes)
        self.confusion = ConfusionMatrix(len(SEGMENTATION_CLASSES))

    def add(self, sample, frame, lb):
        self.confusion.add(frame.results[self.task].labels, sample.seg)

    def result(self):
        full = self.confusion.result(list(SEGMENTATION_CLASSES))
        full["IoU"] = {c: full["IoU"][c] for c in self.classes}
        return full
