"""Segmentation head and codec (background / field / lines).

Module: stride-4 features (B, C_in, H/4, W/4) -> {"logits": (B, K, H/4, W/4)}.
Targets stay at input resolution (thin lines vanish at stride 4); the loss upsamples the
logits instead. Decoding: logits -> label map at the original image size (vocab ids) and the
field boundary polyline.
"""

from __future__ import annotations

import numpy as np
import torch
import torch.nn.functional as F
from torch import nn

from heads.common import output_conv
from heads.decoding import argmax_over_zero, field_boundary, finite_or, sample_grid
from heads.meta import OUTPUT_STRIDE
from unified_net.core.preprocess import Letterbox
from unified_net.core.vocab import SEG_IGNORE, SEGMENTATION_CLASSES

FIELD_BOUNDARY_STEP = 4  # original-image pixels between the boundary's sampled columns


class SegmentationHead(nn.Module):
    def __init__(self, in_channels: int, num_classes: int):
        super().__init__()
        self.logits = output_conv(in_channels, num_classes)

    def forward(self, f4: torch.Tensor, feats: dict[str, torch.Tensor]) -> dict[str, torch.Tensor]:
        return {"logits": self.logits(f4)}


class SegmentationCodec:
    stride = OUTPUT_STRIDE

    def __init__(self, classes: list[str]):
        unknown = [c for c in classes if c not in SEGMENTATION_CLASSES]
        if unknown:
            raise ValueError(f"unknown segmentation classes {unknown}; known: {list(SEGMENTATION_CLASSES)}")
        self.classes = list(classes)
        # Canonical label value -> this task's class index (classes the task drops are ignored).
        self.lut = np.full(256, SEG_IGNORE, np.uint8)
        for i, c in enumerate(self.classes):
            self.lut[SEGMENTATION_CLASSES.index(c)] = i
        # And back: task class index -> vocab id, so decoded maps always hold vocab ids.
        self.vocab_ids = np.array([SEGMENTATION_CLASSES.index(c) for c in self.classes], dtype=np.uint8)
        self.vocab_identity = bool(np.array_equal(self.vocab_ids, np.arange(len(self.vocab_ids))))  # skip a full-image lookup
        self.field_ids = tuple(SEGMENTATION_CLASSES.index(c) for c in ("field", "lines"))

    def encode(self, seg: np.ndarray | None, valid: np.ndarray | None, hw: tuple[int, int]) -> dict[str, np.ndarray]:
        """(H, W) canonical label map or None -> {"labels": (H, W) int64 with 255 = ignore}."""
        if seg is None:
            return {"labels": np.full(hw, SEG_IGNORE, np.int64)}
        labels = self.lut[seg]
        if valid is not None:
            labels = np.where(valid > 0, labels, SEG_IGNORE)
        return {"labels": labels.astype(np.int64)}

    @staticmethod
    def per_sample_loss(logits: torch.Tensor, labels: torch.Tensor, class_weights: torch.Tensor | None) -> torch.Tensor:
        """(B, K, h, w) logits, (B, H, W) labels -> (B,) mean cross-entropy over labelled pixels."""
        up = F.interpolate(logits, size=labels.shape[-2:], mode="bilinear", align_corners=False)
        ce = F.cross_entropy(up, labels, weight=class_weights, ignore_index=SEG_IGNORE, reduction="none")
        counted = (labels != SEG_IGNORE).float()
        return (ce * counted).sum((1, 2)) / counted.sum((1, 2)).clamp(min=1.0)

    def decode(self, maps: dict[str, np.ndarray], lb: Letterbox) -> dict:
        """{"logits": (C, h, w)} of one image -> {"segmentation": (orig_h, orig_w) uint8 vocab
        class ids, "field_boundary": (N, 2) float32 polyline}. Logits are interpolated
        bilinearly at every original pixel (so the padded canvas is never read), then argmax;
        non-finite logits count as 0 (ties go to the first class, background)."""
        origin, step = lb.original_pixel_grid()
        logits = finite_or(maps["logits"], 0.0)
        # Bilinear sampling is linear: sampling the margins over class 0 gives the same argmax
        # with one full-size plane less to interpolate and compare.
        margins = sample_grid(logits[1:] - logits[:1], self.stride, origin, step, (lb.orig_h, lb.orig_w))
        labels = argmax_over_zero(margins)
        seg = labels if self.vocab_identity else self.vocab_ids[labels]
        return {"segmentation": seg, "field_boundary": field_boundary(seg, self.field_ids, FIELD_BOUNDARY_STEP)}
