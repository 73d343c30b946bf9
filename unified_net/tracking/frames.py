"""A parsed Frame's detections and robots given their track ids (and ground velocities).

In: Frames of one topic in time order. Out: the same Frames whose Detection of the tracked
classes and RobotPose items carry `track_id` (and Detection `velocity`, m/s, where the track
lies on the ground). Robot poses are tracked in the image by the mean of their keypoints
(the pose has no ground position of its own); detections on the ground where the camera
geometry places them, else in the image.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import replace

import numpy as np

from unified_net.core.results import Detections, Frame, RobotPoses
from unified_net.tracking.tracker import Tracker, TrackerConfig

TRACKED_CLASSES = ("ball", "robot")  # goal posts stand still: nothing to follow
POSE_KIND = "pose"  # robot poses' tracks: a kind of their own, apart from the robot detections
# Per kind, chosen on six synthetic 10 s matches and checked on three others (README, Tracking):
# a ball blurred by a camera pan stays unseen for a second or more, and a robot hidden behind
# another comes back near where it went (a tighter gate and less acceleration keep it from
# taking a neighbour's track meanwhile). Other kinds (poses) use TrackerConfig's defaults.
KIND_SETTINGS = {"ball": TrackerConfig(max_age=2.0), "robot": TrackerConfig(max_age=4.0, gate_m=0.6, accel_m=2.0)}


def tracker_settings(max_age: float | None = None) -> tuple[TrackerConfig, dict[str, TrackerConfig]]:
    """max_age: seconds a track of any kind survives unseen, or None for each kind's own (KIND_SETTINGS)
    -> (the settings of kinds without their own, the per-kind settings) for Tracker."""
    if max_age is None:
        return TrackerConfig(), dict(KIND_SETTINGS)
    return TrackerConfig(max_age=max_age), {k: replace(c, max_age=max_age) for k, c in KIND_SETTINGS.items()}


class FrameTracker:
    """One topic's tracks. `fps`: the rate that times a frame without a stamp (its index / fps);
    `weak(result name, item)`: the item lies below its task's operating point (FrameParser.weak
    of the model's own parser, the frames coming from its for_tracking parser): it is kept only
    where it continues a track. None: every item is a detection. `max_age`: as tracker_settings."""

    def __init__(self, max_age: float | None = None, classes=TRACKED_CLASSES, fps: float = 30.0,
                 weak: Callable[[str, object], bool] | None = None):
        self.tracker = Tracker(*tracker_settings(max_age))
        self.classes = frozenset(classes)
        self.fps = fps
        self.frames = 0
        self.weak = weak

    def __call__(self, frame: Frame) -> Frame:
        time = frame.stamp_ns / 1e9 if frame.stamp_ns is not None else self.frames / self.fps
        self.frames += 1
        observations, where, weak = [], [], []  # where: (result name, item index)
        for name, result in frame.results.items():
            if isinstance(result, Detections):
                for i, d in enumerate(result.items):
                    if d.cls in self.classes:
                        observations.append((d.cls, (d.x, d.y), d.ground))
                        where.append((name, i))
                        weak.append(self.weak is not None and self.weak(name, d))
            elif isinstance(result, RobotPoses):
                for i, robot in enumerate(result.robots):
                    present = robot.present()
                    if present.any():
                        observations.append((POSE_KIND, tuple(np.asarray(robot.keypoints)[present, :2].mean(0)), None))
                        where.append((name, i))
                        weak.append(self.weak is not None and self.weak(name, robot))
        assigned = dict(zip(where, self.tracker.update(time, observations, weak)))
        results = {}
        for name, result in frame.results.items():
            if isinstance(result, Detections):
                result = replace(result, items=tuple(_tracked(d, assigned.get((name, i))) for i, d in enumerate(result.items) if self._kept(name, d, (name, i), assigned)))
            elif isinstance(result, RobotPoses):
                result = replace(result, robots=tuple(_tracked(r, assigned.get((name, i))) for i, r in enumerate(result.robots) if self._kept(name, r, (name, i), assigned)))
            results[name] = result
        return replace(frame, results=results)

    def _kept(self, name: str, item, key: tuple[str, int], assigned: dict) -> bool:
        """An item stays unless it is weak and continued no track (or is weak and untracked)."""
        return assigned.get(key) is not None or self.weak is None or not self.weak(name, item)


def _tracked(item, assignment: tuple | None):
    """The item with its track id (and, for a detection, its ground velocity) set."""
    if assignment is None:
        return item
    track_id, velocity = assignment
    return replace(item, track_id=track_id, velocity=velocity) if hasattr(item, "velocity") else replace(item, track_id=track_id)


class TopicTrackers:
    """A FrameTracker per topic (frame.topic), each made on the topic's first frame."""

    def __init__(self, max_age: float | None = None, classes=TRACKED_CLASSES, weak: Callable[[str, object], bool] | None = None):
        self.max_age, self.classes, self.weak = max_age, classes, weak
        self.topics: dict[str, FrameTracker] = {}

    def __call__(self, frame: Frame) -> Frame:
        if frame.topic not in self.topics:
            self.topics[frame.topic] = FrameTracker(self.max_age, self.classes, weak=self.weak)
        return self.topics[frame.topic](frame)
