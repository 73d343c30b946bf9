"""Blob detection metrics: per-class precision, recall and F1 by point distance (NimbRoNet's
metric) and, when the predictions carry boxes, box AP at IoU 0.5 (COCO's, by faster-coco-eval).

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
        # Box AP at IoU 0.5 by faster-coco-eval: the labelled classes' boxes of every image as a
        # COCO data set (a class an image does not label adds neither truth nor predictions).
        self.coco_gt: list[dict] = []
        self.coco_dets: list[dict] = []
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
        category = self.classes.index(cls) + 1

        def xywh(box) -> list[float]:
            x1, y1, x2, y2 = (float(v) for v in box)
            return [x1, y1, x2 - x1, y2 - y1]

        for box in gt:
            b = xywh(box)
            self.coco_gt.append({"id": len(self.coco_gt) + 1, "image_id": self.images, "category_id": category, "bbox": b, "area": b[2] * b[3], "iscrowd": 0})
        self.coco_dets += [{"image_id": self.images, "category_id": category, "bbox": xywh(d.box), "score": float(d.score)} for d in preds]

    def box_ap50(self) -> dict[str, float | None]:
        """Per class the COCO box AP at IoU 0.5 (101-point interpolation, up to 100 predictions
        per image; faster-coco-eval), None for a class without truth boxes."""
        out: dict[str, float | None] = dict.fromkeys(self.classes)
        if not self.coco_gt:
            return out
        if not self.coco_dets:
            return {c: (0.0 if self.num_gt[c] else None) for c in self.classes}
        from faster_coco_eval import COCO, COCOeval_faster

        gt = COCO({"images": [{"id": i + 1} for i in range(self.images)], "categories": [{"id": k + 1, "name": c} for k, c in enumerate(self.classes)], "annotations": self.coco_gt})
        ev = COCOeval_faster(gt, gt.loadRes(self.coco_dets), iouType="bbox", print_function=lambda *a, **k: None)
        ev.params.iouThrs = np.array([0.5])
        ev.params.maxDets = [100, 100, 100]
        ev.evaluate()
        ev.accumulate()
        precision = ev.eval["precision"]  # (IoU thresholds, recall points, classes, area ranges, maxDets)
        for k, c in enumerate(self.classes):
            curve = precision[0, :, k, 0, -1]
            out[c] = float(curve[curve > -1].mean()) if (curve > -1).any() else None
        return out

    def result(self) -> dict:
        per_class = {}
        box_ap = self.box_ap50() if self.all_boxed else dict.fromkeys(self.classes)
        for c in self.classes:
            tp, fp, fn = self.tp[c], self.fp[c], self.fn[c]
            per_class[c] = {
                "precision": _ratio(tp, tp + fp),
                "recall": _ratio(tp, tp + fn),
                "F1": _ratio(2 * tp, 2 * tp + fp + fn),
                "box_AP50": box_ap[c],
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
