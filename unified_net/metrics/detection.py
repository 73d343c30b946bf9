"""Blob detection metrics: per-class precision, recall and F1 by point distance (NimbRoNet's
metric) and, when the predictions carry boxes, box AP at IoU 0.5.

In, per image: decoded `Detection`s and ground-truth boxes (N, 4) xyxy with class names, all
in original-image pixels; the classes the image labels (others are skipped, neither false
positive nor false negative); the match distance in original pixels.
Out: {"per_class": {cls: {...}}, "precision", "recall", "F1", "box_AP50"} as fractions, micro
averaged over classes (box_AP50: mean over classes with ground truth), None where undefined.
"""

from __future__ import annotations

from collections.abc import Iterable, Sequence

import numpy as np

from heads.blob import anchor_points
from unified_net.core.results import Detection


def point_distances(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """(N, 2), (M, 2) points -> (N, M) float64 Euclidean distances."""
    a = np.asarray(a, dtype=np.float64).reshape(-1, 2)
    b = np.asarray(b, dtype=np.float64).reshape(-1, 2)
    return np.linalg.norm(a[:, None] - b[None], axis=-1)


def greedy_match(cost: np.ndarray, max_cost: float, scores: np.ndarray | None = None) -> np.ndarray:
    """(N, M) cost (distance, -IoU), max_cost, (N,) scores or None -> (N,) matched column per
    row, -1 = none: one-to-one, rows best score first each to its cheapest free column, or
    without scores the cheapest pairs first."""
    cost = np.asarray(cost)
    match = np.full(cost.shape[0], -1, dtype=np.int64)
    if cost.size == 0:
        return match
    free = np.ones(cost.shape[1], dtype=bool)
    if scores is None:
        for i, j in zip(*np.unravel_index(np.argsort(cost, axis=None), cost.shape)):
            if cost[i, j] > max_cost:
                break
            if match[i] < 0 and free[j]:
                match[i] = j
                free[j] = False
        return match
    for i in np.argsort(-np.asarray(scores), kind="stable"):
        c = np.where(free, cost[i], np.inf)
        j = int(np.argmin(c))
        if c[j] <= max_cost:
            match[i] = j
            free[j] = False
    return match


def box_iou(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """(N, 4), (M, 4) xyxy -> (N, M) IoU."""
    a = np.asarray(a, dtype=np.float64).reshape(-1, 4)
    b = np.asarray(b, dtype=np.float64).reshape(-1, 4)
    lt = np.maximum(a[:, None, :2], b[None, :, :2])
    rb = np.minimum(a[:, None, 2:], b[None, :, 2:])
    inter = np.prod(np.clip(rb - lt, 0, None), axis=-1)
    area = lambda x: np.prod(np.clip(x[:, 2:] - x[:, :2], 0, None), axis=-1)  # noqa: E731
    union = area(a)[:, None] + area(b)[None] - inter
    return np.where(union > 0, inter / np.where(union > 0, union, 1), 0.0)


def average_precision(scores: Sequence[float], is_tp: Sequence[bool], num_gt: int) -> float | None:
    """Area under the precision-recall curve with the monotone precision envelope (VOC 2010+
    all-point interpolation). None without ground truth."""
    if num_gt == 0:
        return None
    if len(scores) == 0:
        return 0.0
    order = np.argsort(-np.asarray(scores), kind="stable")
    tp = np.asarray(is_tp, dtype=np.float64)[order]
    ctp, cfp = np.cumsum(tp), np.cumsum(1 - tp)
    recall = np.concatenate([[0.0], ctp / num_gt, [1.0]])
    precision = np.concatenate([[1.0], ctp / (ctp + cfp), [0.0]])
    precision = np.maximum.accumulate(precision[::-1])[::-1]
    steps = np.nonzero(recall[1:] != recall[:-1])[0]
    return float(np.sum((recall[steps + 1] - recall[steps]) * precision[steps + 1]))


def _ratio(num: int, den: int) -> float | None:
    return None if den == 0 else num / den


class DetectionEvaluator:
    """Accumulates point matches (and box matches at IoU 0.5) over a data set."""

    def __init__(self, classes: Iterable[str], centre_anchored: Iterable[str] = ()):
        self.classes = list(classes)
        self.centre_anchored = frozenset(centre_anchored)  # classes whose anchor is the box centre
        self.tp = dict.fromkeys(self.classes, 0)
        self.fp = dict.fromkeys(self.classes, 0)
        self.fn = dict.fromkeys(self.classes, 0)
        self.box_scores: dict[str, list[float]] = {c: [] for c in self.classes}
        self.box_tp: dict[str, list[bool]] = {c: [] for c in self.classes}
        self.num_gt = dict.fromkeys(self.classes, 0)
        # Every prediction's score and whether it matched a truth point: the PR and F1 curves.
        self.point_scores: dict[str, list[float]] = {c: [] for c in self.classes}
        self.point_matched: dict[str, list[bool]] = {c: [] for c in self.classes}
        self.all_boxed = True
        self.images = 0

    def add(self, detections: Sequence[Detection], gt_boxes: np.ndarray, gt_classes: Sequence[str], labelled: Iterable[str], match_distance: float) -> None:
        self.images += 1
        gt_boxes = np.asarray(gt_boxes, dtype=np.float64).reshape(-1, 4)
        anchors = anchor_points(gt_boxes, list(gt_classes), self.centre_anchored) if len(gt_boxes) else np.zeros((0, 2))
        for cls in self.classes:
            if cls not in set(labelled):
                continue
            preds = [d for d in detections if d.cls == cls]
            gsel = [i for i, c in enumerate(gt_classes) if c == cls]
            match = greedy_match(point_distances([(d.x, d.y) for d in preds], anchors[gsel]), match_distance, np.array([d.score for d in preds]))
            hits = int((match >= 0).sum())
            self.point_scores[cls] += [float(d.score) for d in preds]
            self.point_matched[cls] += [bool(m >= 0) for m in match]
            self.tp[cls] += hits
            self.fp[cls] += len(preds) - hits
            self.fn[cls] += len(gsel) - hits
            self.num_gt[cls] += len(gsel)
            if any(d.box is None for d in preds):
                self.all_boxed = False
                continue
            self._add_boxes(cls, preds, gt_boxes[gsel])

    def _add_boxes(self, cls: str, preds: list[Detection], gt: np.ndarray) -> None:
        scores = np.array([d.score for d in preds])
        match = greedy_match(-box_iou(np.array([d.box for d in preds]).reshape(-1, 4), gt), -0.5, scores)
        for i in np.argsort(-scores, kind="stable"):
            self.box_scores[cls].append(preds[i].score)
            self.box_tp[cls].append(bool(match[i] >= 0))

    def result(self) -> dict:
        per_class = {}
        for c in self.classes:
            tp, fp, fn = self.tp[c], self.fp[c], self.fn[c]
            per_class[c] = {
                "precision": _ratio(tp, tp + fp),
                "recall": _ratio(tp, tp + fn),
                "F1": _ratio(2 * tp, 2 * tp + fp + fn),
                "box_AP50": average_precision(self.box_scores[c], self.box_tp[c], self.num_gt[c]) if self.all_boxed else None,
                "tp": tp,
                "fp": fp,
                "fn": fn,
            }
        tp, fp, fn = (sum(d.values()) for d in (self.tp, self.fp, self.fn))
        aps = [v["box_AP50"] for v in per_class.values() if v["box_AP50"] is not None]
        return {
            "per_class": per_class,
            "precision": _ratio(tp, tp + fp),
            "recall": _ratio(tp, tp + fn),
            "F1": _ratio(2 * tp, 2 * tp + fp + fn),
            "box_AP50": float(np.mean(aps)) if aps and self.all_boxed else None,
            "num_images": self.images,
        }
