"""Field / line segmentation: per-pixel classes background, field, lines (255 = ignore).

Labels used: Sample.seg (and Sample.valid). Output: field_lines.logits (K, H/4, W/4).
"""

from __future__ import annotations

import numpy as np
import torch
from pydantic import Field

from heads.common import masked_mean
from heads.segmentation import SegmentationCodec, SegmentationHead
from tasks.base import Task, TaskOptions
from unified_net.vocab import SEGMENTATION_CLASSES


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
        return SegmentationHead(in_channels, len(self.opts.classes))

    def encode(self, sample, hw):
        t = self.codec.encode(sample.seg, sample.valid, hw)
        t["weight"] = np.float32(1.0 if sample.seg is not None else 0.0)
        return t

    def loss(self, outputs, targets):
        cw = None if self.opts.class_weights is None else torch.tensor(self.opts.class_weights, device=outputs["logits"].device)
        per_sample = self.codec.per_sample_loss(outputs["logits"], targets["labels"], cw)
        return {"ce": masked_mean(per_sample, targets["weight"])}

    def metadata(self):
        return {"classes": list(self.opts.classes)}
