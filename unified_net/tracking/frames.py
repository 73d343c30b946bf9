"""A parsed Frame's detections and robots given their track ids (and ground velocities).

In: Frames of one topic in time order. Out: the same Frames whose Detection of the tracked
classes and RobotPose items carry `track_id` (and Detection `velocity`, m/s, where the track
lies on the ground). Robot poses are tracked in the image by the mean of their keypoints
(the pose has no ground position of its own); detections on the ground where the camera
geometry places them, else in the image.
"""

from __future__ import annotations

from dataclasses import replace

import numpy as np

from unified_net.core.results import Detections, Frame, RobotPoses
from unified_net.tracking.tracker import Tracker, TrackerConfig

TRACKED_CLASSES = ("ball", "robot")  # goal posts stand still: nothing to follow
POSE_KIND = "pose"  # robot poses' tracks: a kind of their own, apart from the robot detections


class FrameTracker:
    """One topic's tracks. `frame_time`: seconds of a frame without a stamp (its index / fps)."""

    def __init__(self, config: TrackerConfig | None = None, classes=TRACKED_CLASSES, fps: float = 30.0):
        self.tracker = Tracker(config)
        self.classes = frozenset(classes)
        self.fps = fps
        self.frames = 0

    def __call__(self, frame: Frame) -> Frame:
        time = frame.stamp_ns / 1e9 if frame.stamp_ns is not None else self.frames / self.fps
        self.frames += 1
        observations, where = [], []  # where: (result name, item index)
        for name, result in frame.results.items():
            if isinstance(result, Detections):
                for i, d in enumerate(result.items):
                    if d.cls in self.classes:
                        observations.append((d.cls, (d.x, d.y), d.ground))
                        where.append((name, i))
            elif isinstance(result, RobotPoses):
                for i, robot in enumerate(result.robots):
                    present = robot.present()
                    if present.any():
                        observations.append((POSE_KIND, tuple(np.asarray(robot.keypoints)[present, :2].mean(0)), None))
                        where.append((name, i))
        assigned: dict[tuple[str, int], tuple] = dict(zip(where, self.tracker.update(time, observations)))
        results = {}
        for name, result in frame.results.items():
            if isinstance(result, Detections):
                items = tuple(replace(d, track_id=assigned[(name, i)][0], velocity=assigned[(name, i)][1]) if (name, i) in assigned else d for i, d in enumerate(result.items))
                result = replace(result, items=items)
            elif isinstance(result, RobotPoses):
                robots = tuple(replace(r, track_id=assigned[(name, i)][0]) if (name, i) in assigned else r for i, r in enumerate(result.robots))
                result = replace(result, robots=robots)
            results[name] = result
        return replace(frame, results=results)


class TopicTrackers:
    """A FrameTracker per topic (frame.topic), each made on the topic's first frame."""

    def __init__(self, config: TrackerConfig | None = None, classes=TRACKED_CLASSES):
        self.config, self.classes = config, classes
        self.topics: dict[str, FrameTracker] = {}

    def __call__(self, frame: Frame) -> Frame:
        if frame.topic not in self.topics:
            self.topics[frame.topic] = FrameTracker(self.config, self.classes)
        return self.topics[frame.topic](frame)
