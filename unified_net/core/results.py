"""Typed per-image results in original-image pixel coordinates (x right, y down).

The parser builds these from raw network maps; inference, evaluation, rerun logging and
the JSON-lines writer all consume them.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from unified_net.core.vocab import KEYPOINT_NAMES


@dataclass(frozen=True)
class Detection:
    """One blob detection: class name, score in [0, 1], anchor point (x, y) in pixels
    (ball: box centre; goal post / robot: bottom centre) and, when the head regresses
    sizes, a box (x1, y1, x2, y2) in pixels. ground: (x, y) in metres in the frame's
    ground frame when the log's camera geometry places it (see geometry), else None."""

    cls: str
    score: float
    x: float
    y: float
    box: tuple[float, float, float, float] | None = None
    ground: tuple[float, float] | None = None

    def to_dict(self) -> dict:
        d = {"class": self.cls, "score": round(float(self.score), 4), "x": round(float(self.x), 2), "y": round(float(self.y), 2)}
        if self.box is not None:
            d["box"] = [round(float(v), 2) for v in self.box]
        if self.ground is not None:
            d["ground"] = [round(float(v), 3) for v in self.ground]
        return d


@dataclass(frozen=True)
class RobotPose:
    """keypoints: (K, 3) float32 x, y, score in pixels; score 0 means the keypoint is missing
    (then x, y are 0 and meaningless). score: the robot's score in [0, 1]."""

    keypoints: np.ndarray
    score: float

    def present(self) -> np.ndarray:
        return self.keypoints[:, 2] > 0

    def to_dict(self) -> dict:
        kps = {}
        for name, (x, y, s) in zip(KEYPOINT_NAMES, self.keypoints.tolist()):
            kps[name] = None if s <= 0 else [round(x, 2), round(y, 2), round(s, 4)]
        return {"score": round(float(self.score), 4), "keypoints": kps}


@dataclass(frozen=True)
class Frame:
    """All results for one image. segmentation: (height, width) uint8 class ids or None;
    field_boundary: (N, 2) float32 polyline (x, y), the topmost field pixel per column, or None;
    ground_frame: the TF frame of the detections' ground positions, None without geometry."""

    width: int
    height: int
    detections: tuple[Detection, ...] = ()
    robots: tuple[RobotPose, ...] = ()
    segmentation: np.ndarray | None = None
    field_boundary: np.ndarray | None = None
    image_id: str = ""
    topic: str = ""
    stamp_ns: int | None = None
    extra: dict = field(default_factory=dict)
    ground_frame: str | None = None

    def to_dict(self, include_segmentation: bool = False) -> dict:
        """Plain-JSON view. The segmentation map is summarised (class pixel shares) unless
        include_segmentation is set, in which case it is a nested list (large)."""
        d: dict = {
            "image_id": self.image_id,
            "width": self.width,
            "height": self.height,
            "detections": [det.to_dict() for det in self.detections],
            "robots": [r.to_dict() for r in self.robots],
        }
        if self.topic:
            d["topic"] = self.topic
        if self.stamp_ns is not None:
            d["stamp_ns"] = int(self.stamp_ns)
        if self.ground_frame is not None:
            d["ground_frame"] = self.ground_frame
        if self.segmentation is not None:
            counts = np.bincount(self.segmentation.ravel(), minlength=1) / max(1, self.segmentation.size)
            d["segmentation_share"] = [round(float(c), 4) for c in counts]
            if include_segmentation:
                d["segmentation"] = self.segmentation.tolist()
        if self.field_boundary is not None:
            d["field_boundary"] = [[round(float(x), 1), round(float(y), 1)] for x, y in self.field_boundary]
        d.update(self.extra)
        return d
