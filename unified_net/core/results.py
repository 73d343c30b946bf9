"""Typed per-image results in original-image pixel coordinates (x right, y down).

A task's decode returns one result object for one image (its own type: `Detections`,
`RobotPoses`, `Segmentation`, or a plugin's); the parser keeps them per task instance in
`Frame.results`. Inference, evaluation, rerun logging and the JSON-lines writer consume them.

A result type provides `to_json()`: the top-level keys it adds to the frame's JSON line. Two
keys are shared: "detections" and "robots" are lists that every result may add to (merged over
the tasks, detections best first); any other key belongs to one task instance, and two results
of one frame naming the same key is an error (`ResultClash`, the parser's ParseError).
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace
from typing import Any, Protocol

import numpy as np

from unified_net.core.vocab import KEYPOINT_NAMES, SEGMENTATION_CLASSES

MERGED_KEYS = ("detections", "robots")  # JSON lists that several tasks' results add to


class ResultClash(ValueError):
    """Two task results of one frame name the same JSON key."""


class TaskResult(Protocol):
    """What a task's decode returns for one image."""

    def json_keys(self) -> tuple[str, ...]: ...

    def to_json(self) -> dict[str, Any]: ...


@dataclass(frozen=True)
class Detection:
    """One blob detection: class name, score in [0, 1], anchor point (x, y) in pixels
    (ball: box centre; goal post / robot: bottom centre) and, when the head regresses
    sizes, a box (x1, y1, x2, y2) in pixels. ground: (x, y) in metres in the frame's
    ground frame when the log's camera geometry places it (see geometry), else None.
    track_id: its track across frames (unified_net.tracking; unique per class and topic) and
    velocity: (vx, vy) m/s in the ground frame, where a track on the ground knows it."""

    cls: str
    score: float
    x: float
    y: float
    box: tuple[float, float, float, float] | None = None
    ground: tuple[float, float] | None = None
    track_id: int | None = None
    velocity: tuple[float, float] | None = None

    def to_dict(self) -> dict:
        d = {"class": self.cls, "score": round(float(self.score), 4), "x": round(float(self.x), 2), "y": round(float(self.y), 2)}
        if self.box is not None:
            d["box"] = [round(float(v), 2) for v in self.box]
        if self.ground is not None:
            d["ground"] = [round(float(v), 3) for v in self.ground]
        if self.track_id is not None:
            d["track_id"] = int(self.track_id)
        if self.velocity is not None:
            d["velocity"] = [round(float(v), 3) for v in self.velocity]
        return d


@dataclass(frozen=True)
class Detections:
    """A detection task's result: its detections, best first; JSON: the shared "detections" list."""

    items: tuple[Detection, ...] = ()

    def json_keys(self) -> tuple[str, ...]:
        return ("detections",)

    def to_json(self) -> dict[str, Any]:
        return {"detections": [d.to_dict() for d in self.items]}


@dataclass(frozen=True)
class RobotPose:
    """keypoints: (K, 3) float32 x, y, score in pixels; score 0 means the keypoint is missing
    (then x, y are 0 and meaningless). score: the robot's score in [0, 1]. names: the K
    keypoint names (the task's vocabulary). track_id: its track across frames, if tracked."""

    keypoints: np.ndarray
    score: float
    names: tuple[str, ...] = KEYPOINT_NAMES
    track_id: int | None = None

    def present(self) -> np.ndarray:
        return self.keypoints[:, 2] > 0

    def to_dict(self) -> dict:
        kps = {}
        for name, (x, y, s) in zip(self.names, self.keypoints.tolist()):
            kps[name] = None if s <= 0 else [round(x, 2), round(y, 2), round(s, 4)]
        d = {"score": round(float(self.score), 4), "keypoints": kps}
        if self.track_id is not None:
            d["track_id"] = int(self.track_id)
        return d


@dataclass(frozen=True)
class RobotPoses:
    """A pose task's result: its robots, best first; JSON: the shared "robots" list."""

    robots: tuple[RobotPose, ...] = ()
    skeleton: tuple[tuple[int, int], ...] = ()

    def json_keys(self) -> tuple[str, ...]:
        return ("robots",)

    def to_json(self) -> dict[str, Any]:
        return {"robots": [r.to_dict() for r in self.robots]}


@dataclass(frozen=True)
class Segmentation:
    """A segmentation task's result. labels: (height, width) uint8 class ids (indices into
    `classes`); boundary: (N, 2) float32 polyline (x, y), the topmost field pixel per column, or
    None. JSON: "segmentation_share" (class name -> pixel share, every class) and "field_boundary"."""

    labels: np.ndarray
    boundary: np.ndarray | None = None
    classes: tuple[str, ...] = SEGMENTATION_CLASSES

    def json_keys(self) -> tuple[str, ...]:
        return ("segmentation_share", "field_boundary", "segmentation")

    def to_json(self, include_labels: bool = False) -> dict[str, Any]:
        counts = np.bincount(self.labels.ravel(), minlength=len(self.classes)) / max(1, self.labels.size)
        d: dict[str, Any] = {"segmentation_share": {name: round(float(c), 4) for name, c in zip(self.classes, counts)}}
        if include_labels:
            d["segmentation"] = self.labels.tolist()
        if self.boundary is not None:
            d["field_boundary"] = [[round(float(x), 1), round(float(y), 1)] for x, y in self.boundary]
        return d


def check_keys(results: dict[str, Any]) -> None:
    """ResultClash when two task results claim one JSON key that is not a shared list."""
    owner: dict[str, str] = {}
    for name, result in results.items():
        for key in result.json_keys():
            if key in MERGED_KEYS:
                continue
            if key in owner:
                raise ResultClash(f"tasks {owner[key]} and {name} both write {key!r} (a result key belongs to one task)")
            owner[key] = name


@dataclass(frozen=True)
class Frame:
    """All results for one image: `results` per task instance (in the config's order);
    `detections`, `robots`, `segmentation` and `field_boundary` are views over them.
    ground_frame: the TF frame of the detections' ground positions, None without geometry.
    Of a recording's frame: topic, index (the frame's position in its topic), stamp_ns (capture
    stamp) and log_time_ns, integer nanoseconds since the epoch; None / "" for a lone image."""

    width: int
    height: int
    results: dict[str, Any] = field(default_factory=dict)
    image_id: str = ""
    topic: str = ""
    stamp_ns: int | None = None
    ground_frame: str | None = None
    wall_clock: bool = True  # stamp_ns is a capture time (False: a video's position: no capture_time in the JSON)
    index: int | None = None
    log_time_ns: int | None = None

    def of_type(self, kind: type) -> list:
        return [r for r in self.results.values() if isinstance(r, kind)]

    @property
    def detections(self) -> tuple[Detection, ...]:
        """Every detection task's detections, best first."""
        return tuple(sorted((d for r in self.of_type(Detections) for d in r.items), key=lambda d: -d.score))

    @property
    def robots(self) -> tuple[RobotPose, ...]:
        return tuple(robot for r in self.of_type(RobotPoses) for robot in r.robots)

    @property
    def segmentation(self) -> np.ndarray | None:
        found = self.of_type(Segmentation)
        return found[0].labels if found else None

    @property
    def field_boundary(self) -> np.ndarray | None:
        found = self.of_type(Segmentation)
        return found[0].boundary if found else None

    def with_detections(self, update, **changes) -> Frame:
        """A copy with every Detections result's items passed through `update` (a tuple of
        Detection -> a tuple of Detection) and the other `changes` made."""
        results = {name: replace(r, items=update(r.items)) if isinstance(r, Detections) else r for name, r in self.results.items()}
        return replace(self, results=results, **changes)

    def to_dict(self, include_segmentation: bool = False) -> dict:
        """Plain-JSON view: exactly the object `infer --jsonl` writes as the frame's line (with
        json.dumps' default separators); the keys of a recording's frame (topic, frame,
        stamp_ns, capture_time, log_time_ns) only where known. The segmentation map is
        summarised (class pixel shares) unless include_segmentation is set, in which case it
        is a nested list (large)."""
        d: dict = {"image_id": self.image_id, "width": self.width, "height": self.height, "detections": [det.to_dict() for det in self.detections], "robots": [r.to_dict() for r in self.robots]}
        if self.topic:
            d["topic"] = self.topic
        if self.stamp_ns is not None:
            d["stamp_ns"] = int(self.stamp_ns)
        if self.ground_frame is not None:
            d["ground_frame"] = self.ground_frame
        for result in self.results.values():
            if isinstance(result, (Detections, RobotPoses)):
                continue  # in the merged lists above
            part = result.to_json(include_segmentation) if isinstance(result, Segmentation) else result.to_json()
            for key, value in part.items():
                if key in MERGED_KEYS:
                    d[key].extend(value)  # a plugin's detections or robots join the shared lists
                else:
                    d[key] = value
        # After the task keys: the order the JSON lines have always had.
        if self.index is not None:
            d["frame"] = int(self.index)
        if self.stamp_ns is not None and self.wall_clock:
            d["capture_time"] = str(np.datetime64(int(self.stamp_ns), "ns")) + "Z"
        if self.log_time_ns is not None:
            d["log_time_ns"] = int(self.log_time_ns)
        return d
