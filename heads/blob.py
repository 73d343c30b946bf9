"""Blob detection head and codec (ball / goal post / robot), NimbRoNet style.

Module: stride-4 features (B, C_in, H/4, W/4) -> {"heatmap": (B, C, H/4, W/4),
"size": (B, 2, H/4, W/4) when box sizes are regressed}. The heatmap is linear (MSE training)
or a sigmoid probability (focal-loss training); both are read alike. One Gaussian blob per object,
anchored at the box centre (ball) or the bottom centre (goal post, robot). "size" holds
the box width and height in input pixels / SIZE_SCALE, read at the anchor cell.
"""

from __future__ import annotations

import numpy as np
import torch
from torch import nn

from heads.common import FOCAL_PRIOR_BIAS, gaussian_peaks, output_conv, pixel_to_cell, pool_mask

SIZE_SCALE = 64.0
CENTRE_ANCHORED = frozenset({"ball"})  # every other class is anchored at its bottom centre


def anchor_points(boxes: np.ndarray, classes: list[str]) -> np.ndarray:
    """(N, 4) xyxy boxes -> (N, 2) anchor points in the same pixels."""
    boxes = np.asarray(boxes, np.float32).reshape(-1, 4)
    cx = (boxes[:, 0] + boxes[:, 2]) / 2
    cy = np.where([c in CENTRE_ANCHORED for c in classes], (boxes[:, 1] + boxes[:, 3]) / 2, boxes[:, 3])
    return np.stack([cx, cy], 1).astype(np.float32)


def box_from_anchor(cls: str, x: float, y: float, w: float, h: float) -> tuple[float, float, float, float]:
    if cls in CENTRE_ANCHORED:
        return (x - w / 2, y - h / 2, x + w / 2, y + h / 2)
    return (x - w / 2, y - h, x + w / 2, y)


class BlobHead(nn.Module):
    def __init__(self, in_channels: int, num_classes: int, box_size: bool, sigmoid: bool = False):
        super().__init__()
        self.heatmap = output_conv(in_channels, num_classes)
        self.size = output_conv(in_channels, 2) if box_size else None
        self.sigmoid = sigmoid
        if sigmoid:
            nn.init.constant_(self.heatmap[-1].bias, FOCAL_PRIOR_BIAS)

    def forward(self, f4: torch.Tensor, feats: dict[str, torch.Tensor]) -> dict[str, torch.Tensor]:
        heat = self.heatmap(f4)
        out = {"heatmap": torch.sigmoid(heat) if self.sigmoid else heat}
        if self.size is not None:
            out["size"] = self.size(f4)
        return out


class BlobCodec:
    """Encode boxes into blob/size targets (decoding lives in unified_net.parser)."""

    stride = 4

    def __init__(self, classes: list[str], sigmas: dict[str, float], box_size: bool):
        self.classes = list(classes)
        self.sigmas = np.array([float(sigmas.get(c, 2.0)) for c in self.classes], np.float32)
        self.box_size = box_size

    def encode(self, boxes, box_classes, labelled, valid, hw: tuple[int, int]) -> dict[str, np.ndarray]:
        """Labels on an (H, W) canvas -> targets at stride 4:
        heatmap (C, h, w), class_weight (C,), mask (1, h, w), size (2, h, w), size_mask (1, h, w).
        labelled=None (source has no detection labels) gives all-zero class weights."""
        s = self.stride
        h, w = hw[0] // s, hw[1] // s
        heat = np.zeros((len(self.classes), h, w), np.float32)
        size = np.zeros((2, h, w), np.float32)
        size_mask = np.zeros((1, h, w), np.float32)
        class_weight = np.array([1.0 if labelled is not None and c in labelled else 0.0 for c in self.classes], np.float32)
        if boxes is not None and len(boxes):
            boxes = np.asarray(boxes, np.float32).reshape(-1, 4)
            anchors = pixel_to_cell(anchor_points(boxes, box_classes), s)
            for ci, cname in enumerate(self.classes):
                sel = [i for i, c in enumerate(box_classes) if c == cname]
                if not sel:
                    continue
                heat[ci] = gaussian_peaks(anchors[sel], np.full(len(sel), self.sigmas[ci]), (h, w))
                for i in sel:
                    u, v = int(round(anchors[i, 0])), int(round(anchors[i, 1]))
                    if 0 <= u < w and 0 <= v < h:
                        size[0, v, u] = (boxes[i, 2] - boxes[i, 0]) / SIZE_SCALE
                        size[1, v, u] = (boxes[i, 3] - boxes[i, 1]) / SIZE_SCALE
                        size_mask[0, v, u] = 1.0
        return {"heatmap": heat, "class_weight": class_weight, "mask": pool_mask(valid, hw, s), "size": size, "size_mask": size_mask}
