"""Segmentation head and codec (background / field / lines).

Module: stride-4 features (B, C_in, H/4, W/4) -> {"logits": (B, K, H/4, W/4)}.
Targets stay at input resolution (thin lines vanish at stride 4); the loss upsamples the
logits instead.
"""

from __future__ import annotations

import numpy as np
import torch
import torch.nn.functional as F
from torch import nn

from heads.common import output_conv
from unified_net.vocab import SEG_IGNORE, SEGMENTATION_CLASSES


class SegmentationHead(nn.Module):
    def __init__(self, in_channels: int, num_classes: int):
        super().__init__()
        self.logits = output_conv(in_channels, num_classes)

    def forward(self, f4: torch.Tensor, feats: dict[str, torch.Tensor]) -> dict[str, torch.Tensor]:
        return {"logits": self.logits(f4)}


class SegmentationCodec:
    stride = 4

    def __init__(self, classes: list[str]):
        unknown = [c for c in classes if c not in SEGMENTATION_CLASSES]
        if unknown:
            raise ValueError(f"unknown segmentation classes {unknown}; known: {list(SEGMENTATION_CLASSES)}")
        self.classes = list(classes)
        # Canonical label value -> this task's class index (classes the task drops are ignored).
        self.lut = np.full(256, SEG_IGNORE, np.uint8)
        for i, c in enumerate(self.classes):
            self.lut[SEGMENTATION_CLASSES.index(c)] = i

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
