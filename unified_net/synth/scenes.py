"""Random labelled scenes: the scene sampler and the rendered frame as a Sample.

In: a numpy Generator (every random choice comes from it), image width/height in pixels,
league "kid" (9 x 6 m field) or "adult" (14 x 9 m). Out: a `Sample` with image (H, W, 3)
uint8 BGR and labels (core.labels): "boxes" (N, 4) float32 xyxy pixels of the *visible*
projection of each ball / goal post / robot, "keypoints" (R, 6, 3) float32 (x, y, v) in
vocab.KEYPOINT_NAMES order aligned with the robot boxes, "segmentation" (H, W) uint8 (0
background, 1 field, 2 lines), optionally "marks" (points); meta with the camera model and
the league. bench_synth: images per second of render_scene on one core.

The synth package by stage: field (league dimensions, field texture), camera (projection),
objects (solids, humanoids, ball, goals), world (the hall and its lighting), ground (floor and
walls ray-cast), render (objects drawn, labels; its docstring says how and the label rules),
sensor (blur, vignetting, noise), scenes (random scenes), dataset (lazy sources and COCO
folders), match (recorded matches).
"""

from __future__ import annotations

import math
import time

import cv2
import numpy as np

from unified_net.core.field import MARK_KINDS, field_marks
from unified_net.core.labels import Points, scene_labels
from unified_net.core.sample import Sample
from unified_net.core.vocab import SEGMENTATION_CLASSES
from unified_net.synth.camera import Camera, sample_camera
from unified_net.synth.field import STRIPE_WEIGHTS, SynthError, field_texture, league_spec
from unified_net.synth.objects import Humanoid, sample_ball, sample_pose, sample_robot_look
from unified_net.synth.render import Frame, Rendered, render_frame
from unified_net.synth.world import sample_world


def _in_view_point(rng: np.random.Generator, cam: Camera, near: float, far: float) -> tuple[float, float]:
    dist = rng.uniform(near, far)
    bearing = cam.yaw + rng.uniform(-0.6, 0.6) * cam.hfov
    return cam.position[0] + dist * math.cos(bearing), cam.position[1] + dist * math.sin(bearing)


_POSE_P = [0.3, 0.35, 0.15, 0.2]  # standing, walking, kicking, fallen
_POSE_CDF = np.cumsum(_POSE_P) / np.sum(_POSE_P)


def sample_frame(rng: np.random.Generator, width: int = 640, height: int = 480, league: str = "kid") -> Frame:
    """A random still: camera, 0-8 robots (most in view) in random poses, a ball (mostly)."""
    spec = league_spec(league)
    world = sample_world(rng, league)
    cam = sample_camera(rng, spec, width, height)
    scale = spec.robot_height[1]
    # Robots and ball stay on the field or just beyond its lines (not behind the goals).
    lim_x, lim_y = spec.length / 2 + 0.2, spec.width / 2 + 0.4
    taken = [(cam.position[0], cam.position[1])]
    robots = []
    for _ in range(int(rng.integers(0, 9))):
        for _try in range(20):
            if rng.random() < 0.75:
                x, y = _in_view_point(rng, cam, 0.6 * scale, 8 * scale)
            else:
                x, y = rng.uniform(-lim_x, lim_x), rng.uniform(-lim_y, lim_y)
            if abs(x) < lim_x and abs(y) < lim_y and all(math.hypot(x - a, y - b) > 0.55 * scale for a, b in taken):
                break
        else:
            continue
        taken.append((x, y))
        # = rng.choice(4, p=_POSE_P), draw for draw, without its per-call set-up cost
        name = ("standing", "walking", "kicking", "fallen")[int(np.searchsorted(_POSE_CDF, rng.random(), side="right"))]
        robots.append(Humanoid(sample_robot_look(rng, spec), sample_pose(rng, name), x, y, rng.uniform(-math.pi, math.pi), pose_name=name))
    ball = None
    if rng.random() < 0.9:
        r = spec.ball_diameter / 2
        for _try in range(20):
            x, y = _in_view_point(rng, cam, 0.3, 9 * scale) if rng.random() < 0.8 else (rng.uniform(-lim_x, lim_x), rng.uniform(-lim_y, lim_y))
            if abs(x) < lim_x and abs(y) < lim_y and all(math.hypot(x - a, y - b) > 0.2 * scale for a, b in taken):
                ball = sample_ball(rng, np.array([x, y, r]))
                break
    blur = (rng.uniform(2, 9), rng.uniform(0, math.pi)) if rng.random() < 0.3 else None
    return Frame(world, cam, robots, ball, blur)


def visible_marks(frame: Frame, seg: np.ndarray) -> tuple[np.ndarray, list[str]]:
    """The field marks (core.field.field_marks) the camera sees -> (N, 2) image points (pixels)
    and their kinds. A mark is visible
    where its point is inside the image and a line pixel of the rendered label map lies within
    a pixel of it (a robot or the ball in front hides it)."""
    marks = field_marks(frame.world.spec)
    if not marks:
        return np.zeros((0, 2), np.float32), []
    uv, _ = frame.camera.project(np.array([[x, y, 0.0] for _, (x, y) in marks]))
    h, w = seg.shape
    points, kinds = [], []
    for (kind, _), (u, v) in zip(marks, uv):
        if not (np.isfinite(u) and np.isfinite(v) and 1 <= u < w - 1 and 1 <= v < h - 1):
            continue
        j, i = int(u), int(v)
        if (seg[i - 1 : i + 2, j - 1 : j + 2] == SEGMENTATION_CLASSES.index("lines")).any():
            points.append([u, v])
            kinds.append(kind)
    return np.asarray(points, np.float32).reshape(-1, 2), kinds


def to_sample(frame: Frame, rendered: Rendered, group: str = "", image_id: str = "", source: str = "synthetic", marks: bool = False) -> Sample:
    """A rendered frame as a Sample; with `marks`, the visible field marks (L/T/X) as the points
    labels["marks"] (a task that detects them reads them; the others ignore them)."""
    labels = scene_labels(rendered.boxes, rendered.box_classes, rendered.keypoints, rendered.seg)
    if marks:
        labels["marks"] = Points(*visible_marks(frame, rendered.seg), MARK_KINDS)
    return Sample(
        image=rendered.image, source=source, image_id=image_id, group=group, labels=labels, valid=None,
        meta={"camera": frame.camera.to_dict(), "league": frame.world.spec.name},
    )


def render_scene(rng: np.random.Generator, width: int = 640, height: int = 480, league: str = "kid", group: str = "", marks: bool = False) -> Sample:
    """One random labelled scene (see the module docstring; `marks`: the field marks too);
    deterministic in the rng state."""
    if width < 16 or height < 16:
        raise SynthError(f"image size {width}x{height} is too small (at least 16x16)")
    frame = sample_frame(rng, width, height, league)
    return to_sample(frame, render_frame(frame, rng), group=group, marks=marks)


def bench_synth(n: int = 50, width: int = 640, height: int = 480, league: str = "kid") -> float:
    """Images per second of render_scene on one core (OpenCV threads set to 1)."""
    threads = cv2.getNumThreads()
    cv2.setNumThreads(1)
    try:
        for variant in range(len(STRIPE_WEIGHTS)):  # textures are built once per process
            field_texture(league, variant)
        render_scene(np.random.default_rng(0), width, height, league)
        start = time.perf_counter()
        for i in range(n):
            render_scene(np.random.default_rng([0, i]), width, height, league)
        return n / (time.perf_counter() - start)
    finally:
        cv2.setNumThreads(threads)
