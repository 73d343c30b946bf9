"""Segmentation metrics from one confusion matrix over the whole data set (not averaged per
image or batch).

In, per image: predicted and ground-truth (H, W) label maps of class ids (255 = ignore in the
GT). Out: per-class IoU, their mean over classes that occur, pixel accuracy, as fractions;
None for a class that neither the GT nor the prediction contains.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from unified_net.core.vocab import SEG_IGNORE


class ConfusionMatrix:
    """matrix[g, p] = number of pixels of GT class g predicted as class p."""

    def __init__(self, num_classes: int, ignore: int = SEG_IGNORE):
        self.num_classes = num_classes
        self.ignore = ignore
        self.matrix = np.zeros((num_classes, num_classes), dtype=np.int64)

    def add(self, pred: np.ndarray, gt: np.ndarray) -> None:
        pred, gt = np.asarray(pred), np.asarray(gt)
        if pred.shape != gt.shape:
            raise ValueError(f"prediction {pred.shape} and ground truth {gt.shape} label maps differ in size")
        keep = (gt != self.ignore) & (gt < self.num_classes)
        idx = gt[keep].astype(np.int64) * self.num_classes + np.clip(pred[keep].astype(np.int64), 0, self.num_classes - 1)
        self.matrix += np.bincount(idx, minlength=self.num_classes**2).reshape(self.num_classes, self.num_classes)

    def iou(self) -> np.ndarray:
        """(K,) IoU per class, NaN where the class is in neither GT nor prediction."""
        tp = np.diag(self.matrix).astype(np.float64)
        union = self.matrix.sum(0) + self.matrix.sum(1) - tp
        with np.errstate(invalid="ignore", divide="ignore"):
            return np.where(union > 0, tp / union, np.nan)

    def pixel_accuracy(self) -> float | None:
        total = self.matrix.sum()
        return None if total == 0 else float(np.trace(self.matrix) / total)

    def result(self, class_names: Sequence[str]) -> dict:
        iou = self.iou()
        defined = iou[~np.isnan(iou)]
        return {
            "IoU": {name: (None if np.isnan(v) else float(v)) for name, v in zip(class_names, iou)},
            "mIoU": float(defined.mean()) if len(defined) else None,
            "pixel_accuracy": self.pixel_accuracy(),
        }
