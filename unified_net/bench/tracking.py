"""The cost of tracking per frame (`bench`): FrameTracker on a simulated topic.

In: the number of frames and robots. Out: the median milliseconds per frame of tracking one
frame's results (a ball and the robots as detections on the ground, the robots again as
poses in the image), as `infer` tracks them after parsing.
"""

from __future__ import annotations

import time

import numpy as np

from unified_net.core.results import Detection, Detections, Frame, RobotPose, RobotPoses
from unified_net.tracking.frames import FrameTracker

TARGET_MS = 2.0  # issue 33: tracking may cost at most this per frame


def simulated_frames(frames: int, robots: int, seed: int = 0, fps: float = 30.0) -> list[Frame]:
    """Frames of a ball and `robots` robots walking about on the ground, with small noise."""
    rng = np.random.default_rng(seed)
    pos = rng.uniform(-3, 3, (robots + 1, 2))
    vel = rng.normal(0, 1.0, (robots + 1, 2))
    out = []
    for k in range(frames):
        pos = pos + vel / fps
        seen = pos + rng.normal(0, 0.05, pos.shape)
        px = 320 + 60 * seen
        dets = [Detection("ball", 0.9, *px[0], ground=tuple(seen[0]))] + [Detection("robot", 0.8, *p, ground=tuple(g)) for p, g in zip(px[1:], seen[1:])]
        poses = [RobotPose(np.array([[x, y - 40 + 10 * j, 0.8] for j in range(6)], np.float32), 0.8) for x, y in px[1:]]
        out.append(Frame(640, 480, {"detections": Detections(tuple(dets)), "poses": RobotPoses(tuple(poses))}, stamp_ns=int(k / fps * 1e9)))
    return out


def tracking_ms(frames: int = 300, robots: int = 4) -> float:
    """Median ms per frame of FrameTracker over `frames` simulated frames (a fresh tracker)."""
    track = FrameTracker()
    times = []
    for frame in simulated_frames(frames, robots):
        t0 = time.perf_counter()
        track(frame)
        times.append((time.perf_counter() - t0) * 1e3)
    return float(np.median(times))
