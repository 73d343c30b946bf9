"""Tracks of points across frames: a constant-velocity Kalman filter per track (OpenCV's
cv2.KalmanFilter) and one-to-one assignment per frame (scipy's linear_sum_assignment).

In: per frame its time (seconds) and observations (kind, image point (x, y) pixels, ground
point (x, y) metres or None). Out: for each observation its track id (int, unique per kind)
and, for a track on the ground, its velocity (vx, vy) in m/s in the ground frame.

A track lives in the space of its first observation: on the ground (metres) when the camera
geometry placed it, else in the image (pixels); observations of the other space never join
it. A track survives misses up to `max_age` seconds and then ends; a new observation that no
track takes within the gate starts one. Each kind may have settings of its own (`kinds`).
Weak observations (below their operating point, e.g. a ball blurred by a camera pan) only
continue tracks, in a second assignment after the others.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass

import cv2
import numpy as np

GROUND, IMAGE = "ground", "image"


@dataclass(frozen=True)
class TrackerConfig:
    """gate_m / gate_px: the farthest an observation may lie from a track's prediction to join
    it (metres on the ground, pixels in the image); max_age: seconds a track survives without an
    observation; accel_m / accel_px: the process noise, the acceleration a track may show
    (m/s^2, px/s^2); noise_m / noise_px: the measurement noise (m, px), one standard deviation;
    speed_m / speed_px: how fast a new track may be moving (the spread of its unknown velocity)."""

    gate_m: float = 1.0
    gate_px: float = 80.0
    max_age: float = 0.5
    accel_m: float = 4.0
    accel_px: float = 800.0
    noise_m: float = 0.15
    noise_px: float = 6.0
    speed_m: float = 5.0
    speed_px: float = 500.0


@dataclass
class Track:
    id: int
    kind: str
    space: str
    filter: cv2.KalmanFilter
    accel: float  # the process noise: acceleration (m/s^2 or px/s^2) of the track's space
    time: float  # seconds: the last observation
    clock: float  # seconds: the time the filter's state refers to (it coasts through misses)
    hits: int = 1


def _filter(xy: np.ndarray, noise: float, speed: float) -> cv2.KalmanFilter:
    """A constant-velocity filter (state x, y, vx, vy) started at `xy`, its velocity unknown
    (zero, with a spread of `speed`)."""
    kf = cv2.KalmanFilter(4, 2)
    kf.measurementMatrix = np.array([[1, 0, 0, 0], [0, 1, 0, 0]], np.float32)
    kf.measurementNoiseCov = np.eye(2, dtype=np.float32) * noise**2
    kf.statePost = np.array([[xy[0]], [xy[1]], [0], [0]], np.float32)
    kf.errorCovPost = np.diag([noise**2, noise**2, speed**2, speed**2]).astype(np.float32)
    return kf


def _predict(track: Track, time: float) -> np.ndarray:
    """Advance the track's filter to `time` (white-acceleration process noise) -> predicted
    (x, y). OpenCV's predict also makes the prediction the filter's state, so a track that is
    not observed coasts on from there."""
    kf, dt = track.filter, max(time - track.clock, 1e-3)
    track.clock = time
    kf.transitionMatrix = np.array([[1, 0, dt, 0], [0, 1, 0, dt], [0, 0, 1, 0], [0, 0, 0, 1]], np.float32)
    q = track.accel**2
    g = np.array([[dt**4 / 4, dt**3 / 2], [dt**3 / 2, dt**2]], np.float32) * q
    cov = np.zeros((4, 4), np.float32)
    cov[np.ix_([0, 2], [0, 2])] = g
    cov[np.ix_([1, 3], [1, 3])] = g
    kf.processNoiseCov = cov
    return kf.predict()[:2, 0].copy()


class Tracker:
    """Tracks per kind (e.g. one per detection class): `update` once per frame, in time order.
    `kinds`: a kind's own settings (the others use `config`)."""

    def __init__(self, config: TrackerConfig | None = None, kinds: Mapping[str, TrackerConfig] | None = None):
        self.config = config or TrackerConfig()
        self.kinds = dict(kinds or {})
        self.tracks: list[Track] = []
        self.next_id: dict[str, int] = {}

    def settings(self, kind: str) -> TrackerConfig:
        return self.kinds.get(kind, self.config)

    def update(self, time: float, observations: list[tuple[str, tuple[float, float], tuple[float, float] | None]],
               weak: list[bool] | None = None) -> list[tuple[int, tuple[float, float] | None] | None]:
        """One frame at `time` (seconds) -> per observation (track id, ground velocity or None).
        `weak[i]`: observation i lies below its operating point; the weak ones join only the
        tracks the others left (ByteTrack's second association), never start one, and get None
        where they join none."""
        weak = weak or [False] * len(observations)
        self.tracks = [t for t in self.tracks if time - t.time <= self.settings(t.kind).max_age]
        out: list[tuple[int, tuple[float, float] | None] | None] = [None] * len(observations)
        for kind in dict.fromkeys(k for k, _, _ in observations):
            tracks = [t for t in self.tracks if t.kind == kind]
            predicted = [_predict(t, time) for t in tracks]
            for second in (False, True):
                idx = [i for i, (k, _, _) in enumerate(observations) if k == kind and weak[i] == second]
                points = [(GROUND, np.asarray(observations[i][2], np.float32)) if observations[i][2] is not None else (IMAGE, np.asarray(observations[i][1], np.float32)) for i in idx]
                taken = self._assign(self.settings(kind), tracks, predicted, points)
                for row, i in enumerate(idx):
                    space, xy = points[row]
                    track = taken.get(row)
                    if track is None and second:
                        continue
                    if track is None:
                        track = self._start(kind, space, xy, time)
                    else:
                        track.filter.correct(xy.reshape(2, 1))
                        track.time, track.hits = time, track.hits + 1
                    state = track.filter.statePost[:, 0]
                    out[i] = (track.id, (float(state[2]), float(state[3])) if space == GROUND and track.hits > 1 else None)
                joined = {id(t) for t in taken.values()}
                left = [j for j, t in enumerate(tracks) if id(t) not in joined]
                tracks, predicted = [tracks[j] for j in left], [predicted[j] for j in left]
        return out

    @staticmethod
    def _assign(c: TrackerConfig, tracks: list[Track], predicted: list[np.ndarray], points: list[tuple[str, np.ndarray]]) -> dict[int, Track]:
        """Observation row -> the track it joins (Hungarian assignment on distance to each
        track's prediction, within the gate of its space)."""
        if not tracks or not points:
            return {}
        gate = {GROUND: c.gate_m, IMAGE: c.gate_px}
        cost = np.full((len(points), len(tracks)), 1e9)
        for r, (space, xy) in enumerate(points):
            for j, (t, p) in enumerate(zip(tracks, predicted)):
                d = float(np.hypot(*(xy - p)))
                if t.space == space and d <= gate[space]:
                    cost[r, j] = d
        from scipy.optimize import linear_sum_assignment  # scipy: imported on the first frame with tracks, not by `--help`

        rows, cols = linear_sum_assignment(cost)
        return {int(r): tracks[j] for r, j in zip(rows, cols) if cost[r, j] < 1e9}

    def _start(self, kind: str, space: str, xy: np.ndarray, time: float) -> Track:
        c = self.settings(kind)
        accel, noise, speed = (c.accel_m, c.noise_m, c.speed_m) if space == GROUND else (c.accel_px, c.noise_px, c.speed_px)
        track_id = self.next_id.get(kind, 1)
        self.next_id[kind] = track_id + 1
        track = Track(track_id, kind, space, _filter(xy, noise, speed), accel, time, time)
        self.tracks.append(track)
        return track
