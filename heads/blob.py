"""Blob detection head and codec (ball / goal post / robot), NimbRoNet style.

Module: stride-4 features (B, C_in, H/4, W/4) -> {"heatmap": (B, C, H/4, W/4),
"size": (B, 2, H/4, W/4) when box sizes are regressed}. The heatmap is linear (MSE training)
or a sigmoid probability (focal-loss training); both are read alike. One Gaussian blob per object,
anchored at the box centre (the task's `centre_anchored` classes: the ball) or at the bottom
centre (every other class: goal posts, robots stand on the ground). "size" holds
the box width and height in input pixels / SIZE_SCALE, read at the anchor cell.
Codec: boxes -> targets (`encode`), and one image's maps -> `results.Detection`s (`decode`).
"""

from __future__ import annotations

import numpy as np
import torch
from torch import nn

from heads.common import FOCAL_PRIOR_BIAS, gaussian_peaks, output_conv, pixel_to_cell, pool_mask
from heads.decoding import cell_to_input, find_peaks_per_map
from heads.meta import HeadMeta
from unified_net.core.preprocess import Letterbox
from unified_net.core.results import Detection

SIZE_SCALE = 64.0


def anchor_points(boxes: np.ndarray, classes: list[str], centre_anchored: frozenset[str] | set[str]) -> np.ndarray:
    """(N, 4) xyxy boxes -> (N, 2) anchor points in the same pixels: the box centre for the
    classes in `centre_anchored`, the bottom centre for the others."""
    boxes = np.asarray(boxes, np.float32).reshape(-1, 4)
    cx = (boxes[:, 0] + boxes[:, 2]) / 2
    cy = np.where([c in centre_anchored for c in classes], (boxes[:, 1] + boxes[:, 3]) / 2, boxes[:, 3])
    return np.stack([cx, cy], 1).astype(np.float32)


def box_from_anchor(centred: bool, x: float, y: float, w: float, h: float) -> tuple[float, float, float, float]:
    if centred:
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
    """Boxes <-> blob/size maps for the vocabulary `classes` (`centre_anchored`: the classes
    anchored at their box centre). `thresholds` (one per class, the operating points) and
    `nms_distance` (input pixels) are used by decoding only."""

    nms_kernel = 3

    def __init__(self, classes: list[str], sigmas: dict[str, float], box_size: bool, thresholds: tuple[float, ...] | None = None, nms_distance: float = 12.0,
                 centre_anchored: frozenset[str] = frozenset(), stride: int = 4):
        self.classes = list(classes)
        self.centre_anchored = frozenset(centre_anchored)
        self.stride = stride
        self.sigmas = np.array([float(sigmas.get(c, 2.0)) for c in self.classes], np.float32)
        self.box_size = box_size
        self.thresholds = tuple(thresholds) if thresholds is not None else (0.3,) * len(self.classes)
        if len(self.thresholds) != len(self.classes):
            raise ValueError(f"{len(self.thresholds)} thresholds for the classes {self.classes}")
        self.nms_distance = float(nms_distance)

    @classmethod
    def from_meta(cls, meta: HeadMeta, sigmas: dict[str, float], box_size: bool, nms_distance: float = 12.0) -> BlobCodec:
        """The codec of a task's contract: its classes, their anchors, the heatmap's stride and
        the "threshold" operating point (one per class)."""
        thresholds = dict(meta.operating_points).get("threshold")
        return cls(list(meta.classes), sigmas, box_size, thresholds, nms_distance, frozenset(meta.centre_anchored), meta.map("heatmap").stride)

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
            anchors = pixel_to_cell(anchor_points(boxes, box_classes, self.centre_anchored), s)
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

    def decode(self, maps: dict[str, np.ndarray], lb: Letterbox) -> dict:
        """{"heatmap": (C, h, w)[, "size": (2, h, w)]} of one image -> {"detections": tuple of
        Detection in original pixels, best first}."""
        heat, size = maps["heatmap"], maps.get("size")
        s = self.stride
        out = []
        per_class = find_peaks_per_map(heat, min(self.thresholds), kernel=self.nms_kernel, min_distance=self.nms_distance / s)
        limit = np.array([lb.orig_w, lb.orig_h], np.float32)
        for cls, threshold, peaks in zip(self.classes, self.thresholds, per_class):
            peaks = peaks[peaks[:, 2] > threshold]
            if not len(peaks):
                continue
            anchors = cell_to_input(peaks[:, :2], s)
            keep = lb.inside_content(anchors, slack=s / 2)
            peaks, anchors = peaks[keep], anchors[keep]
            points = np.clip(lb.to_original(anchors), 0, limit).tolist()
            boxes: list = [None] * len(peaks)
            if size is not None:
                iu = np.clip(np.rint(peaks[:, 0]).astype(np.int64), 0, size.shape[2] - 1)
                iv = np.clip(np.rint(peaks[:, 1]).astype(np.int64), 0, size.shape[1] - 1)
                wh = size[:, iv, iu].T.astype(np.float64)  # (n, 2) box width, height in size units
                wh = np.where(np.isfinite(wh), np.maximum(wh, 0.0), 0.0) * SIZE_SCALE
                centred = cls in self.centre_anchored
                corners = [box_from_anchor(centred, x, y, bw, bh) for (x, y), (bw, bh) in zip(anchors.tolist(), wh.tolist())]
                corners = np.clip(lb.to_original(np.array(corners).reshape(-1, 2, 2)), 0, limit)
                boxes = [tuple(c) for c in corners.reshape(-1, 4).tolist()]
            for score, (ox, oy), box in zip(peaks[:, 2].tolist(), points, boxes):
                out.append(Detection(cls, min(1.0, score), ox, oy, box))
        out.sort(key=lambda d: -d.score)
        return {"detections": tuple(out)}
