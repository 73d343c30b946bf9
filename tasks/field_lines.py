"""Field / line segmentation: per-pixel classes background, field, lines (255 = ignore).

Labels used: the sample's mask named by the `labels` option, default "segmentation"
(core.labels.Mask, its classes matched to this task's by name), and Sample.valid. Output: field_lines.logits (K, H/4, W/4).
"""

from __future__ import annotations

import numpy as np
import torch
from pydantic import Field

from heads.common import masked_mean
from heads.meta import HeadMeta, MapSpec
from heads.segmentation import SegmentationCodec, SegmentationHead
from tasks.base import Task, TaskOptions
from unified_net.core.labels import Mask
from unified_net.core.results import Segmentation
from unified_net.core.sample import Sample
from unified_net.core.vocab import SEGMENTATION_CLASSES
from unified_net.metrics import pct
from unified_net.metrics.plots import plot_confusion
from unified_net.metrics.segmentation import ConfusionMatrix


class FieldLinesOptions(TaskOptions):
    classes: list[str] = Field(default_factory=lambda: list(SEGMENTATION_CLASSES))
    labels: str = "segmentation"  # the Sample label (a mask) the classes are read from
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
        mask = mask_label(sample, self.opts.labels)
        t = self.codec.encode(None if mask is None else mask.values_in(SEGMENTATION_CLASSES), sample.valid, hw)
        t["weight"] = np.float32(1.0 if mask is not None else 0.0)
        return t

    def reads(self):
        return {self.opts.labels: None}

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
        return self.opts.labels in sample.labels

    def evaluator(self):
        return SegmentationEvaluator(self.name, self.opts.classes, self.opts.labels)

    def plot_options(self):
        return self.evaluation_options()

    def plot(self, evaluator, folder):
        """The confusion matrix of the task's classes (confusion_<task>.png)."""
        ids = [SEGMENTATION_CLASSES.index(c) for c in self.opts.classes]
        return [plot_confusion(evaluator.confusion.matrix[np.ix_(ids, ids)], self.opts.classes, self.name, folder)]

    def report_lines(self, result):
        ious = "  ".join(f"{c} {pct(v)}" for c, v in result["IoU"].items())
        return [f"segmentation IoU: {ious}  mIoU {pct(result['mIoU'])}  pixel accuracy {pct(result['pixel_accuracy'])}"]

    def headline(self, result):
        return {f"IoU {c}": v for c, v in result.get("IoU", {}).items() if v is not None}


def mask_label(sample: Sample, name: str) -> Mask | None:
    """The sample's mask label `name`; None where the sample does not carry it; ValueError
    naming the sample when the label is of another kind."""
    label = sample.labels.get(name)
    if label is not None and not isinstance(label, Mask):
        raise ValueError(f"sample {sample.source}/{sample.image_id}: label {name!r} holds {type(label).__name__}, not a mask")
    return label


class SegmentationEvaluator:
    """Confusion over vocab ids (decoded maps hold vocab ids); reports the task's classes."""

    def __init__(self, task: str, classes, labels: str = "segmentation"):
        self.task, self.labels = task, labels
        self.classes = list(classes)
        self.confusion = ConfusionMatrix(len(SEGMENTATION_CLASSES))

    def add(self, sample, frame, lb):
        mask = mask_label(sample, self.labels)
        if mask is None:
            return  # not labelled here
        self.confusion.add(frame.results[self.task].labels, mask.values_in(SEGMENTATION_CLASSES))

    def result(self):
        full = self.confusion.result(list(SEGMENTATION_CLASSES))
        full["IoU"] = {c: full["IoU"][c] for c in self.classes}
        return full
