"""Synthetic RoboCup humanoid scenes with exact labels for detection, segmentation and pose.

In: a numpy Generator (every random choice comes from it), image width/height in pixels,
league "kid" (9 x 6 m field) or "adult" (14 x 9 m). Out: a `Sample` with image (H, W, 3)
uint8 BGR, boxes (N, 4) float32 xyxy pixels of the *visible* projection of each ball /
goal post / robot, keypoints (R, 6, 3) float32 (x, y, v) in vocab.KEYPOINT_NAMES order
aligned with the robot boxes, seg (H, W) uint8 (0 background, 1 field, 2 lines).

World frame: metres, origin at the centre mark, x along the field towards a goal, y to the
left, z up. Pixels follow the project's grid convention (see heads.common).

How an image is made: the ground and the hall walls are ray-cast on a half-resolution grid
of rays (undistorted once per lens; the floor hit of a ray is a homography of its undistorted
coordinates) and the texture coordinates interpolated to every pixel: each ray hits the floor
or a wall; floor hits look up a top-down field texture (stripes, grass noise, anti-aliased
lines, carpet extent) with cv2.remap, which also gives the field and line masks. Robots,
people, clutter and goals are convex solids (boxes and octagonal prisms) projected with the
camera model and filled with OpenCV in painter's order (far objects first, then far parts
first); the ball is shaded per pixel with its patch pattern. An id buffer drawn with the same
polygons gives the visible boxes and the keypoint occlusions, so the labels agree with the
pixels by construction. For speed (bench_synth, one core) the frame stays float32 BGR with
the white balance already in every colour, the whole-frame steps are single OpenCV calls, and
everything per object is projected and tested in one numpy pass before the drawing loop.

Label choices:
- Things standing on the carpet (robots, ball, goals) are *field* in `seg`: the mask is the
  ground class behind them, except that lines they hide become field (a hidden line is not
  visible). People and clutter stand beyond the carpet, so what is behind them is background.
- Keypoint v: 2 visible, 1 hidden by another part of the same robot (labelled, e.g. a hand
  behind the own trunk), 0 out of frame or hidden by another object (x = y = 0 then).
- A ball / post / robot gets a box when at least MIN_VISIBLE_PIXELS of it are visible.
"""

from __future__ import annotations

import json
import math
import time
from collections.abc import Iterator, Sequence
from dataclasses import dataclass, field
from functools import cached_property, lru_cache
from pathlib import Path

import cv2
import numpy as np
from tqdm import tqdm

from unified_net.core.config import SourceConfig
from unified_net.data.sample import Sample
from unified_net.core.outputs import staged
from unified_net.core.vocab import DETECTION_CLASSES, KEYPOINT_NAMES, SKELETON

MIN_VISIBLE_PIXELS = 6
NEAR = 0.05  # metres: geometry closer to the camera plane is not drawn
TEXTURE_RES = 0.01  # metres per texel of the top-down field texture
TEXTURE_MARGIN = 2.0  # metres of floor beyond the carpet kept in the texture


class SynthError(ValueError):
    """Bad input to the renderer or a synthetic dataset folder that cannot be read; the
    message names the file or argument and the problem."""


@dataclass(frozen=True)
class FieldSpec:
    """Field dimensions in metres from the RoboCup humanoid league rules (letters as in the
    rules' field drawing). Lengths of rectangles are to the outer edges of their lines."""

    name: str
    length: float  # A
    width: float  # B
    goal_depth: float  # C
    goal_width: float  # D, between the inner edges of the posts
    goal_area_length: float  # E
    goal_area_width: float  # F
    penalty_mark_distance: float  # G, from the goal line
    centre_circle_diameter: float  # H
    border: float  # I, carpet beyond the outer lines
    penalty_area_length: float  # J
    penalty_area_width: float  # K
    goal_height: float
    post_diameter: float
    ball_diameter: float
    robot_height: tuple[float, float]
    camera_height: tuple[float, float]
    line_width: float = 0.05


LEAGUES = {
    "kid": FieldSpec("kid", 9.0, 6.0, 0.6, 2.6, 1.0, 3.0, 1.5, 1.5, 1.0, 2.0, 5.0, 1.2, 0.10, 0.15, (0.40, 0.95), (0.35, 0.90)),
    "adult": FieldSpec("adult", 14.0, 9.0, 0.6, 2.6, 1.0, 4.0, 2.1, 3.0, 1.0, 3.0, 6.0, 1.8, 0.12, 0.21, (1.20, 1.80), (1.00, 1.65)),
}


@lru_cache(maxsize=256)
def _radial_limit(k1: float, k2: float) -> tuple[float, float]:
    """Camera._radial_limit for distortion k1, k2 (cached: the grid of every frame asks)."""
    if k1 == 0.0 and k2 == 0.0:
        return math.inf, math.inf
    r = np.linspace(0.0, 6.0, 6001)
    slope = 1 + 3 * k1 * r**2 + 5 * k2 * r**4
    low = np.nonzero(slope < 0.1)[0]
    if len(low) == 0:
        return math.inf, math.inf
    r_lim = float(r[low[0]])
    return r_lim, r_lim * (1 + k1 * r_lim**2 + k2 * r_lim**4)


def league_spec(league: str) -> FieldSpec:
    if league not in LEAGUES:
        raise SynthError(f"unknown league {league!r}; known leagues: {', '.join(LEAGUES)}")
    return LEAGUES[league]


# ----------------------------------------------------------------------------- camera


@dataclass(frozen=True)
class Camera:
    """Pinhole camera with radial distortion. Intrinsics from the horizontal field of view:
    fx = fy = (width / 2) / tan(hfov / 2), principal point at the image centre. Pose: optical
    centre `position` (x, y, z) in world metres, `yaw` (pan, radians, 0 looks along +x,
    positive turns left), `pitch` (tilt, positive looks down), `roll` (about the optical axis).
    Distortion on normalised coordinates: r_d = r (1 + k1 r^2 + k2 r^4), continued linearly
    beyond the radius where it stops growing, so that no far point folds back into view."""

    width: int
    height: int
    hfov: float
    position: tuple[float, float, float]
    yaw: float
    pitch: float
    roll: float = 0.0
    k1: float = 0.0
    k2: float = 0.0

    def __post_init__(self) -> None:
        # Plain Python floats: numpy float64 scalars would promote every float32 pixel array.
        for name in ("hfov", "yaw", "pitch", "roll", "k1", "k2"):
            object.__setattr__(self, name, float(getattr(self, name)))
        object.__setattr__(self, "position", tuple(float(v) for v in self.position))

    @cached_property
    def fx(self) -> float:
        return self.width / 2.0 / math.tan(self.hfov / 2.0)

    @property
    def cx(self) -> float:
        return self.width / 2.0

    @property
    def cy(self) -> float:
        return self.height / 2.0

    @cached_property
    def rotation(self) -> np.ndarray:
        """(3, 3) world -> camera; rows are the camera's right, down and forward axes."""
        cy, sy, cp, sp = math.cos(self.yaw), math.sin(self.yaw), math.cos(self.pitch), math.sin(self.pitch)
        forward = np.array([cp * cy, cp * sy, -sp])
        right = np.array([sy, -cy, 0.0])
        down = np.cross(forward, right)
        cr, sr = math.cos(self.roll), math.sin(self.roll)
        return np.stack([cr * right + sr * down, -sr * right + cr * down, forward])

    @property
    def _radial_limit(self) -> tuple[float, float]:
        """(r_lim, r_d(r_lim)): where d r_d / d r falls to 0.1 (inf when it never does)."""
        return _radial_limit(self.k1, self.k2)

    def distort(self, r: np.ndarray) -> np.ndarray:
        """Undistorted normalised radius -> distorted radius (monotonic)."""
        r_lim, rd_lim = self._radial_limit
        rd = r * (1 + self.k1 * r**2 + self.k2 * r**4)
        if math.isinf(r_lim):
            return rd
        return np.where(r <= r_lim, rd, rd_lim + (r - r_lim))

    def to_camera(self, points: np.ndarray) -> np.ndarray:
        """(N, 3) world -> (N, 3) camera coordinates (x right, y down, z forward)."""
        return (np.asarray(points, dtype=np.float64) - np.asarray(self.position)) @ self.rotation.T

    def project(self, points: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(N, 3) world points -> (uv (N, 2) pixels, depth (N,) metres along the optical
        axis). Points with depth <= NEAR get uv = nan."""
        pc = self.to_camera(points)
        z = pc[:, 2]
        behind = z <= NEAR
        xy = pc[:, :2] / np.where(behind, 1.0, z)[:, None]  # normalised coordinates
        if self.k1 or self.k2:
            r2 = np.einsum("ni,ni->n", xy, xy)
            if r2.max(initial=0.0) <= self._radial_limit[0] ** 2:  # the polynomial part only
                xy *= (1 + self.k1 * r2 + self.k2 * r2 * r2)[:, None]
            else:
                r = np.sqrt(r2)
                xy *= (self.distort(r) / np.maximum(r, 1e-12))[:, None]
        uv = xy * self.fx + (self.cx, self.cy)
        uv[behind] = np.nan
        return uv, z

    def undistort_radius(self, rd: np.ndarray) -> np.ndarray:
        """Distorted normalised radius -> undistorted radius (inverse of `distort`)."""
        r_lim = self._radial_limit[0]
        top = 6.0 if math.isinf(r_lim) else r_lim + 1.0
        r = np.linspace(0.0, top, 4001)
        return np.interp(rd, self.distort(r), r)

    def pixel_rays(self, xs: np.ndarray | None = None, ys: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """World ray directions (not normalised) through the image points of the grid
        xs x ys (pixel coordinates; default: every pixel centre): three (len(ys), len(xs))
        float32 arrays dx, dy, dz."""
        xs = np.arange(self.width) + 0.5 if xs is None else np.asarray(xs, float)
        ys = np.arange(self.height) + 0.5 if ys is None else np.asarray(ys, float)
        xn, yn = self.undistorted_grid(xs, ys)
        rot = self.rotation.astype(np.float32)
        shape = (len(ys), len(xs))
        return tuple(np.broadcast_to(xn * rot[0, i] + yn * rot[1, i] + rot[2, i], shape) for i in range(3))

    def undistorted_grid(self, xs: np.ndarray, ys: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Pixel coordinates xs (W,), ys (H,) -> undistorted normalised camera coordinates
        (xn, yn) of the grid xs x ys, float32: (1, W) and (H, 1) without distortion, else
        both (H, W)."""
        xn = ((np.asarray(xs, float) - self.cx) / self.fx).astype(np.float32)[None, :]
        yn = ((np.asarray(ys, float) - self.cy) / self.fx).astype(np.float32)[:, None]
        if self.k1 or self.k2:
            # The factor depends on the radius only: on a grid symmetric about the principal
            # point (even image sizes) one quadrant is computed and mirrored.
            qw, qh = _mirror_half(xn[0]), _mirror_half(yn[:, 0])
            qx, qy = xn[:, :qw], yn[:qh]
            factor = _mirrored(_mirrored(self._undistort_factor(qx * qx + qy * qy), xn.shape[1], 1), yn.shape[0], 0)
            xn, yn = xn * factor, yn * factor
        return xn, yn

    def _undistort_factor(self, rd2: np.ndarray) -> np.ndarray:
        """Squared distorted normalised radii (float32, any shape) -> r / r_d (float32), the
        factor that undistorts normalised coordinates. A table over r_d (4096 entries,
        linearly interpolated) instead of a search per pixel, which cost more than the rest
        of the ray set-up; rays reproject onto their pixels as closely as with a search."""
        rd = np.sqrt(rd2)
        top = max(float(rd.max()), 1e-6)
        nodes = np.linspace(0.0, top, 4096)
        table = (self.undistort_radius(nodes) / np.maximum(nodes, 1e-12)).astype(np.float32)
        table[0] = 1.0  # r / r_d -> 1 at the centre, where d r_d / d r = 1
        pos = rd * np.float32(4095 / top)
        idx = np.minimum(pos.astype(np.intp), 4094)
        frac = np.subtract(pos, idx, dtype=np.float32)  # int - float32 would promote to float64
        return np.take(table, idx) + frac * np.take(np.diff(table), idx)

    def to_dict(self) -> dict:
        return {
            "width": self.width, "height": self.height, "hfov_deg": round(math.degrees(self.hfov), 4),
            "fx": round(self.fx, 4), "fy": round(self.fx, 4), "cx": self.cx, "cy": self.cy,
            "k1": round(self.k1, 6), "k2": round(self.k2, 6),
            "position": [round(float(v), 4) for v in self.position],
            "yaw": round(self.yaw, 5), "pitch": round(self.pitch, 5), "roll": round(self.roll, 5),
        }


def _mirror_half(v: np.ndarray) -> int:
    """Coordinates v (N,) -> how many leading ones determine all of them by v[N - 1 - i] = -v[i]:
    ceil(N / 2) when v is symmetric about 0, else N."""
    return -(-len(v) // 2) if np.array_equal(v[::-1], -v) else len(v)


def _mirrored(half: np.ndarray, n: int, axis: int) -> np.ndarray:
    """Undo _mirror_half along an axis: the leading part (k along axis) of an array that is
    symmetric along it -> the whole array (n along axis)."""
    k = half.shape[axis]
    if k == n:
        return half
    rest = np.flip(np.take(half, np.arange(n - k), axis=axis), axis=axis)
    return np.concatenate([half, rest], axis=axis)


# ----------------------------------------------------------------------------- field texture


def _field_lines(spec: FieldSpec) -> list[tuple[tuple[float, float], tuple[float, float]]]:
    """Line segments (centre lines, world metres) of the markings except the centre circle."""
    half_l, half_w, lw = spec.length / 2, spec.width / 2, spec.line_width / 2
    xo, yo = half_l - lw, half_w - lw
    segs = [((-xo, -yo), (xo, -yo)), ((xo, -yo), (xo, yo)), ((xo, yo), (-xo, yo)), ((-xo, yo), (-xo, -yo)), ((0.0, -yo), (0.0, yo))]
    for sign in (-1.0, 1.0):
        for depth, width in ((spec.goal_area_length, spec.goal_area_width), (spec.penalty_area_length, spec.penalty_area_width)):
            x_in = sign * (half_l - depth + lw)
            y = width / 2 - lw
            segs += [((sign * xo, -y), (x_in, -y)), ((x_in, -y), (x_in, y)), ((x_in, y), (sign * xo, y))]
        px = sign * (half_l - spec.penalty_mark_distance)
        segs += [((px - 0.05, 0.0), (px + 0.05, 0.0)), ((px, -0.05), (px, 0.05))]
    segs.append(((-0.05, 0.0), (0.05, 0.0)))  # centre mark across the halfway line
    return segs


@dataclass(frozen=True)
class FieldTexture:
    """Top-down texture of the hall floor around the carpet, uint8 channels: grass shade
    (128 = mean, stripes + noise) times grass coverage / 255, grass coverage, line coverage
    (255 = full; grass + line <= 255, the rest is hall floor), carpet coverage (grass + line,
    what the field mask thresholds; a fourth channel also makes cv2.remap about twice as fast
    as three). With the shade premultiplied, every colour is a linear function of the first
    three channels. Texel (row, col) is centred on world (x0 + (col + 0.5) res, y0 + (row + 0.5) res)."""

    texels: np.ndarray
    x0: float
    y0: float
    res: float


STRIPE_WEIGHTS = (0.5, 0.25, 0.0)  # texture variants: share of mowing stripes in the grass shade


@lru_cache(maxsize=6)
def field_texture(league: str, variant: int = 0) -> FieldTexture:
    """The texture of a league's field (variant: index into STRIPE_WEIGHTS), built once per
    process from a fixed seed."""
    spec = league_spec(league)
    res = TEXTURE_RES
    half_x = spec.length / 2 + spec.border + TEXTURE_MARGIN
    half_y = spec.width / 2 + spec.border + TEXTURE_MARGIN
    cols, rows = int(round(2 * half_x / res)), int(round(2 * half_y / res))
    x0, y0 = -half_x, -half_y
    xs = x0 + (np.arange(cols, dtype=np.float32) + 0.5) * res
    ys = y0 + (np.arange(rows, dtype=np.float32) + 0.5) * res

    # Mowing stripes across the field, 18 along its length, with soft edges.
    stripe_w = spec.length / 18
    phase = np.abs(((xs + spec.length / 2) / stripe_w) % 2.0 - 1.0)  # triangle wave in [0, 1]
    stripe = np.clip((phase - 0.5) * 20, -1, 1)
    rng = np.random.default_rng(7)
    noise = np.zeros((rows, cols), np.float32)
    for scale, weight in ((64, 0.45), (16, 0.3), (4, 0.15), (1, 0.1)):
        small = rng.standard_normal((max(2, rows // scale), max(2, cols // scale))).astype(np.float32)
        noise += weight * cv2.resize(small, (cols, rows), interpolation=cv2.INTER_CUBIC)
    noise /= 3 * noise.std()
    sw = STRIPE_WEIGHTS[variant]
    shade = np.clip(128 + 127 * (sw * stripe[None, :] + (1 - sw) * noise), 0, 255).astype(np.uint8)

    lines = np.zeros((rows, cols), np.uint8)
    shift = 3

    def tex(x: float, y: float) -> tuple[int, int]:
        return int(round(((x - x0) / res - 0.5) * (1 << shift))), int(round(((y - y0) / res - 0.5) * (1 << shift)))

    thickness = max(1, int(round(spec.line_width / res)))
    for a, b in _field_lines(spec):
        cv2.line(lines, tex(*a), tex(*b), 255, thickness, cv2.LINE_AA, shift)
    radius = (spec.centre_circle_diameter / 2 - spec.line_width / 2) / res
    cv2.circle(lines, tex(0.0, 0.0), int(round(radius * (1 << shift))), 255, thickness, cv2.LINE_AA, shift)

    carpet = np.zeros((rows, cols), np.uint8)
    inside_x = np.abs(xs) <= spec.length / 2 + spec.border
    inside_y = np.abs(ys) <= spec.width / 2 + spec.border
    carpet[np.ix_(inside_y, inside_x)] = 255
    lines[carpet == 0] = 0
    grass = (carpet.astype(np.uint16) * (255 - lines) // 255).astype(np.uint8)
    shaded = (shade.astype(np.uint16) * grass // 255).astype(np.uint8)
    return FieldTexture(np.ascontiguousarray(np.stack([shaded, grass, lines, grass + lines], axis=2)), x0, y0, res)


# ----------------------------------------------------------------------------- solids

# Box corners k have signs (bit0, bit1, bit2) along the box axes; faces list corners cyclically.
_BOX_SIGNS = np.array([[(k & 1) * 2 - 1, (k >> 1 & 1) * 2 - 1, (k >> 2 & 1) * 2 - 1] for k in range(8)], dtype=np.float64)
_BOX_FACES = np.array([[0, 2, 6, 4], [1, 3, 7, 5], [0, 1, 5, 4], [2, 3, 7, 6], [0, 1, 3, 2], [4, 5, 7, 6]])
_BOX_FACE_AXIS = np.array([0, 0, 1, 1, 2, 2])
_BOX_FACE_SIGN = np.array([-1.0, 1.0, -1.0, 1.0, -1.0, 1.0])
_OCT = 8
_PRISM_FACES = np.array(
    [[i, (i + 1) % _OCT, _OCT + (i + 1) % _OCT, _OCT + i] for i in range(_OCT)]
    + [[_OCT + 0, _OCT + 1, _OCT + 2, _OCT + 3], [_OCT + 0, _OCT + 3, _OCT + 4, _OCT + 7], [_OCT + 4, _OCT + 5, _OCT + 6, _OCT + 7]]
    + [[0, 1, 2, 3], [0, 3, 4, 7], [4, 5, 6, 7]]
)


@dataclass
class Solid:
    """A convex polyhedron: verts (V, 3) world, faces (F, 4) vertex indices, outward unit
    normals (F, 3), one BGR colour (0-255) and the id written to the id buffer."""

    verts: np.ndarray
    faces: np.ndarray
    normals: np.ndarray
    colour: np.ndarray
    pid: int


def box_solids(centres: np.ndarray, axes: np.ndarray, halfs: np.ndarray, colours: np.ndarray, pids: list[int]) -> list[Solid]:
    """Boxes: centres (P, 3), axes (P, 3, 3) with the unit axes as columns, half sizes (P, 3)."""
    corners = centres[:, None, :] + np.einsum("pij,pkj->pki", axes, _BOX_SIGNS[None] * halfs[:, None, :])
    normals = axes[:, :, _BOX_FACE_AXIS].transpose(0, 2, 1) * _BOX_FACE_SIGN[None, :, None]
    return [Solid(corners[p], _BOX_FACES, normals[p], colours[p], pids[p]) for p in range(len(centres))]


def prism_solid(a: np.ndarray, b: np.ndarray, radius: float, colour: np.ndarray, pid: int) -> Solid:
    """An octagonal prism (a round post or bar) with its axis from a to b."""
    a, b = np.asarray(a, float), np.asarray(b, float)
    axis = (b - a) / np.linalg.norm(b - a)
    ref = np.array([0.0, 0.0, 1.0]) if abs(axis[2]) < 0.9 else np.array([1.0, 0.0, 0.0])
    e1 = np.cross(axis, ref)
    e1 /= np.linalg.norm(e1)
    e2 = np.cross(axis, e1)
    ang = (np.arange(_OCT) + 0.5) * 2 * math.pi / _OCT
    ring = radius / math.cos(math.pi / _OCT) * (np.cos(ang)[:, None] * e1 + np.sin(ang)[:, None] * e2)
    verts = np.concatenate([a + ring, b + ring])
    mid = (np.arange(_OCT) + 1.0) * 2 * math.pi / _OCT
    sides = np.cos(mid)[:, None] * e1 + np.sin(mid)[:, None] * e2
    normals = np.concatenate([sides, np.repeat(axis[None], 3, 0), np.repeat(-axis[None], 3, 0)])
    return Solid(verts, _PRISM_FACES, normals, np.asarray(colour, float), pid)


# ----------------------------------------------------------------------------- humanoids

# Parts of a humanoid, in drawing-id order; keypoints sit inside the head, trunk, lower arms
# (hands) and feet. A keypoint counts as visible (v=2) when its pixel shows one of these parts
# of its own robot (its part or the neighbouring one).
PARTS = ("head", "trunk", "r_upper_arm", "r_lower_arm", "l_upper_arm", "l_lower_arm", "r_thigh", "r_shank", "r_foot", "l_thigh", "l_shank", "l_foot")
KEYPOINT_VISIBLE_PARTS = ((0,), (1,), (3, 2), (5, 4), (8, 7), (11, 10))
_DIM_NAMES = ("foot_h", "foot_len", "foot_w", "shank", "thigh", "leg_t", "hip_w", "trunk_h", "trunk_w", "trunk_d", "neck", "head_w", "head_d", "head_h", "upper_arm", "lower_arm", "arm_t")
_ROBOT_DIMS = np.array([0.035, 0.17, 0.09, 0.21, 0.20, 0.075, 0.065, 0.27, 0.25, 0.15, 0.03, 0.16, 0.15, 0.15, 0.17, 0.18, 0.06])
_HUMAN_DIMS = np.array([0.04, 0.15, 0.06, 0.24, 0.24, 0.07, 0.055, 0.30, 0.24, 0.12, 0.03, 0.09, 0.11, 0.12, 0.18, 0.20, 0.05])


@dataclass
class Look:
    """How one humanoid looks: dims (metres, _DIM_NAMES order), colours (12, 3) per part."""

    dims: np.ndarray
    colours: np.ndarray

    @cached_property
    def d(self) -> dict[str, float]:
        return dict(zip(_DIM_NAMES, (float(v) for v in self.dims)))


def _scaled_dims(proportions: np.ndarray, height: float) -> np.ndarray:
    """Body proportions -> dims in metres for a humanoid of the given standing height."""
    d = dict(zip(_DIM_NAMES, proportions))
    tall = d["foot_h"] + d["shank"] + d["thigh"] + d["trunk_h"] + d["neck"] + d["head_h"]
    return proportions * (height / tall)


@dataclass
class Pose:
    """Joint angles in radians, index 0 = right side, 1 = left side. hip/shoulder pitch > 0
    swings the limb forward, knee/elbow > 0 bends it, shoulder roll > 0 lifts the arm sideways."""

    hip: np.ndarray
    knee: np.ndarray
    shoulder: np.ndarray
    shoulder_roll: np.ndarray
    elbow: np.ndarray
    lean: float = 0.0
    head_yaw: float = 0.0
    fall: str | None = None  # "front", "back", "right", "left": lying on that side


@dataclass
class Humanoid:
    """A robot or a person: look, joint angles, position on the floor (m) and heading (rad)."""

    look: Look
    pose: Pose
    x: float
    y: float
    yaw: float
    pose_name: str = "standing"


def _unit(v: np.ndarray) -> np.ndarray:
    return v / np.linalg.norm(v, axis=-1, keepdims=True)


def _rot_z(a: float) -> np.ndarray:
    c, s = math.cos(a), math.sin(a)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


_FALL_ROTATIONS = {
    "front": np.array([[0.0, 0, 1], [0, 1, 0], [-1, 0, 0]]),  # +z (up) -> +x: lying face down
    "back": np.array([[0.0, 0, -1], [0, 1, 0], [1, 0, 0]]),
    "right": np.array([[1.0, 0, 0], [0, 0, 1], [0, -1, 0]]),  # up -> -y: lying on its right side
    "left": np.array([[1.0, 0, 0], [0, 0, -1], [0, 1, 0]]),
}


_DIM = {name: i for i, name in enumerate(_DIM_NAMES)}
_SIDE_SIGN = np.array([-1.0, 1.0])  # side 0 is the right one, towards the humanoid's -y


def humanoid_geometry(h: Humanoid) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Forward kinematics: (centres (12, 3), axes (12, 3, 3), halfs (12, 3)) of PARTS in the
    world and the 6 keypoints (6, 3): head centre, trunk centre, hand (end of the lower
    arm), foot centre. The lowest corner touches the ground."""
    return tuple(a[0] for a in humanoids_geometry([h]))


def humanoids_geometry(hs: Sequence[Humanoid]) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """humanoid_geometry of N humanoids at once (numpy over all of them instead of small
    arrays per limb): centres (N, 12, 3), axes (N, 12, 3, 3), halfs (N, 12, 3), keypoints (N, 6, 3)."""
    n = len(hs)
    dims = np.array([h.look.dims for h in hs], float).reshape(n, len(_DIM_NAMES))
    d = {name: dims[:, i] for name, i in _DIM.items()}  # each (N,)
    poses = [h.pose for h in hs]
    hip, knee, shoulder, roll, elbow = np.array([[p.hip, p.knee, p.shoulder, p.shoulder_roll, p.elbow] for p in poses], float).reshape(n, 5, 2).transpose(1, 0, 2)
    lean = np.array([p.lean for p in poses], float)
    head_yaw = np.array([p.head_yaw for p in poses], float)
    sl, cl, zero = np.sin(lean), np.cos(lean), np.zeros(n)
    up, fwd, ey = np.stack([sl, zero, cl], -1), np.stack([cl, zero, -sl], -1), np.array([0.0, 1.0, 0.0])
    th, tw, at, lt = d["trunk_h"], d["trunk_w"], d["arm_t"], d["leg_t"]

    def col(v: np.ndarray) -> np.ndarray:  # (N,) or (N, 2) -> broadcastable against (..., 3)
        return v[..., None] if v.ndim == 2 else v[:, None, None]

    # Arms per side (N, 2, 3): pitch is relative to the leaning trunk; roll lifts the arm out
    # to its own side.
    shoulder_at = (up * (0.9 * th)[:, None])[:, None, :] + ey * col(_SIDE_SIGN * (tw / 2 + at / 2)[:, None])
    cr, sr = np.cos(roll), np.sin(roll)

    def arm(pitch: np.ndarray) -> np.ndarray:
        rel = pitch - lean[:, None]
        return np.stack([np.sin(rel) * cr, _SIDE_SIGN * sr, -np.cos(rel) * cr], -1)

    upper, lower = arm(shoulder), arm(shoulder + elbow)
    elbow_at = shoulder_at + upper * col(d["upper_arm"])
    hands = elbow_at + lower * col(0.85 * d["lower_arm"])
    # Legs per side (N, 2, 3).
    hip_at = ey * col(_SIDE_SIGN * d["hip_w"][:, None])
    zero2 = np.zeros((n, 2))
    thigh = np.stack([np.sin(hip), zero2, -np.cos(hip)], -1)
    shank = np.stack([np.sin(hip - knee), zero2, -np.cos(hip - knee)], -1)
    knee_at = hip_at + thigh * col(d["thigh"])
    feet = knee_at + shank * col(d["shank"]) + np.stack([0.2 * d["foot_len"], zero, -d["foot_h"] / 2], -1)[:, None, :]

    # Segments in PARTS order 2, 3, 4, 5 (arms) and 6, 7, 9, 10 (legs): start, unit direction, length.
    a0 = np.stack([upper[:, 0], lower[:, 0], upper[:, 1], lower[:, 1], thigh[:, 0], shank[:, 0], thigh[:, 1], shank[:, 1]], 1)
    starts = np.stack([shoulder_at[:, 0], elbow_at[:, 0], shoulder_at[:, 1], elbow_at[:, 1], hip_at[:, 0], knee_at[:, 0], hip_at[:, 1], knee_at[:, 1]], 1)
    lengths = np.stack([d["upper_arm"], d["lower_arm"]] * 2 + [d["thigh"], d["shank"]] * 2, 1)
    thick = np.stack([at, 0.9 * at] * 2 + [lt, 0.9 * lt] * 2, 1)
    a1 = ey - a0[..., 1:2] * a0
    a1 /= np.linalg.norm(a1, axis=-1, keepdims=True)
    a2 = np.cross(a0, a1)

    chy, shy = np.cos(head_yaw)[:, None], np.sin(head_yaw)[:, None]
    trunk_c = up * (th / 2)[:, None]
    head_c = up * (th + d["neck"] + d["head_h"] / 2)[:, None]
    centres, axes, halfs = np.empty((n, 12, 3)), np.empty((n, 12, 3, 3)), np.empty((n, 12, 3))
    centres[:, 0], axes[:, 0], halfs[:, 0] = head_c, np.stack([chy * fwd + shy * ey, -shy * fwd + chy * ey, up], -1), np.stack([d["head_d"] / 2, d["head_w"] / 2, d["head_h"] / 2], -1)
    centres[:, 1], axes[:, 1], halfs[:, 1] = trunk_c, np.stack([fwd, np.broadcast_to(ey, (n, 3)), up], -1), np.stack([d["trunk_d"] / 2, tw / 2, th / 2], -1)
    seg_parts = [2, 3, 4, 5, 6, 7, 9, 10]
    centres[:, seg_parts] = starts + a0 * (lengths / 2)[..., None]
    axes[:, seg_parts] = np.stack([a0, a1, a2], -1)
    halfs[:, seg_parts] = np.stack([lengths / 2, thick / 2, thick / 2], -1)
    centres[:, [8, 11]], axes[:, [8, 11]] = feet, np.eye(3)
    halfs[:, [8, 11]] = np.stack([d["foot_len"] / 2, d["foot_w"] / 2, d["foot_h"] / 2], -1)[:, None, :]
    keypoints = np.stack([head_c, trunk_c, hands[:, 0], hands[:, 1], feet[:, 0], feet[:, 1]], 1)

    rot = np.array([_rot_z(h.yaw) @ _FALL_ROTATIONS[h.pose.fall] if h.pose.fall else _rot_z(h.yaw) for h in hs], float).reshape(n, 3, 3)
    centres, keypoints = np.einsum("nij,npj->npi", rot, centres), np.einsum("nij,npj->npi", rot, keypoints)
    axes = np.einsum("nij,npjk->npik", rot, axes)
    lowest = (centres[..., 2] - np.abs(axes[:, :, 2, :] * halfs).sum(-1)).min(-1, initial=np.inf)
    offset = np.stack([[h.x for h in hs], [h.y for h in hs], -lowest], -1).reshape(n, 1, 3)
    return centres + offset, axes, halfs, keypoints + offset


def sample_pose(rng: np.random.Generator, name: str) -> Pose:
    """A random pose of one kind: standing, walking, kicking or fallen."""
    u = rng.uniform
    knee = u(0.1, 0.5)
    pose = Pose(
        hip=np.full(2, knee / 2), knee=np.full(2, knee), shoulder=u(-0.2, 0.3, 2), shoulder_roll=u(0.05, 0.35, 2),
        elbow=u(0.0, 0.8, 2), lean=u(-0.05, 0.15), head_yaw=u(-0.6, 0.6),
    )
    if name == "walking":
        return walking_pose(pose, u(0, 2 * math.pi), u(0.25, 0.5))
    if name == "kicking":
        side = int(rng.integers(2))
        pose.hip[side], pose.knee[side] = u(0.5, 1.1), u(0.1, 0.7)
        pose.shoulder_roll[:] = u(0.3, 0.9, 2)
        pose.lean = u(-0.15, 0.05)
    if name == "fallen":
        pose.hip, pose.knee = u(-0.3, 1.2, 2), u(0.0, 1.5, 2)
        pose.shoulder, pose.shoulder_roll, pose.elbow = u(-1.5, 2.5, 2), u(0.0, 1.2, 2), u(0.0, 1.5, 2)
        pose.fall = ("front", "back", "right", "left")[int(rng.integers(4))]
    return pose


def walking_pose(base: Pose, phase: float, amplitude: float) -> Pose:
    """Gait at `phase` (radians): legs swing in anti-phase, the swing leg bends its knee,
    arms swing against the legs."""
    s = math.sin(phase)
    knee0 = float(base.knee.mean())
    hip = np.array([knee0 / 2 + amplitude * s, knee0 / 2 - amplitude * s])
    knee = np.array([knee0 + 1.4 * amplitude * max(0.0, math.cos(phase)), knee0 + 1.4 * amplitude * max(0.0, -math.cos(phase))])
    shoulder = np.array([-0.8 * amplitude * s, 0.8 * amplitude * s])
    return Pose(hip=hip, knee=knee, shoulder=shoulder, shoulder_roll=base.shoulder_roll.copy(), elbow=base.elbow.copy(), lean=base.lean, head_yaw=base.head_yaw)


_ROBOT_PALETTE = np.array([[30, 30, 30], [60, 60, 65], [200, 200, 200], [235, 235, 235], [150, 150, 155], [40, 90, 200], [200, 120, 30], [30, 30, 160], [120, 40, 40], [90, 160, 200]], float)
_TEAM_COLOURS = np.array([[200, 60, 30], [40, 40, 210], [200, 40, 200], [210, 200, 40]], float)
_SKIN = np.array([[60, 90, 140], [80, 120, 180], [110, 150, 210], [40, 60, 100]], float)


def sample_robot_look(rng: np.random.Generator, spec: FieldSpec) -> Look:
    height = rng.uniform(*spec.robot_height)
    dims = _scaled_dims(_ROBOT_DIMS * rng.uniform(0.85, 1.15, len(_ROBOT_DIMS)), height)
    body, limbs = _ROBOT_PALETTE[rng.integers(len(_ROBOT_PALETTE), size=2)]
    colours = np.tile(limbs, (12, 1))
    colours[[0, 1]] = body
    if rng.random() < 0.7:
        colours[1] = _TEAM_COLOURS[rng.integers(len(_TEAM_COLOURS))]
    colours[[8, 11]] = _ROBOT_PALETTE[rng.integers(len(_ROBOT_PALETTE))]
    return Look(dims, np.clip(colours * rng.uniform(0.85, 1.15, (12, 1)), 0, 255))


def sample_person_look(rng: np.random.Generator) -> Look:
    dims = _scaled_dims(_HUMAN_DIMS * rng.uniform(0.9, 1.1, len(_HUMAN_DIMS)), rng.uniform(1.5, 1.95))
    shirt, trousers = rng.uniform(20, 230, 3), rng.uniform(20, 160, 3)
    skin = _SKIN[rng.integers(len(_SKIN))]
    colours = np.array([skin, shirt, shirt, skin, shirt, skin, trousers, trousers, [30, 30, 30], trousers, trousers, [30, 30, 30]], float)
    return Look(dims, colours)


# ----------------------------------------------------------------------------- world


@dataclass
class Ball:
    position: np.ndarray  # centre (3,)
    orientation: np.ndarray  # (3, 3) ball frame -> world
    base: np.ndarray  # BGR
    patch: np.ndarray


@dataclass
class World:
    """Everything that stays fixed while a match is recorded: field, hall, lighting,
    appearance, people and clutter. Colours BGR 0-255 before white balance."""

    spec: FieldSpec
    grass: np.ndarray
    line: np.ndarray
    floor: np.ndarray
    texture_variant: int  # index into STRIPE_WEIGHTS
    grass_contrast: float  # relative brightness swing of the grass shade
    room: tuple[float, float, float]  # half length, half width, wall height (m)
    wall_texture: np.ndarray  # (rows, cols, 3) float32: columns along the perimeter, row 0 at the ceiling
    light_dir: np.ndarray  # unit vector the light travels along (z < 0)
    ambient: float
    diffuse: float
    shadow: float
    gain: np.ndarray  # (3,) white balance times exposure
    vignette: float
    noise_std: float
    goal_colour: np.ndarray
    net_colour: np.ndarray
    people: list[Humanoid] = field(default_factory=list)
    clutter: list[Solid] = field(default_factory=list)

    def __post_init__(self) -> None:
        # Plain floats and float32 colours keep the per-pixel arithmetic in float32.
        for name in ("grass_contrast", "ambient", "diffuse", "shadow", "vignette", "noise_std"):
            setattr(self, name, float(getattr(self, name)))
        self.room = tuple(float(v) for v in self.room)
        for name in ("grass", "line", "floor", "gain", "goal_colour", "net_colour"):
            setattr(self, name, np.asarray(getattr(self, name), np.float32))

    @cached_property
    def goals(self) -> tuple[list["Solid"], list["Solid"], np.ndarray]:
        return goal_solids(self)


_ICO = _unit(np.array([[0, 1, p] for p in (-1.618, 1.618)] + [[0, -1, p] for p in (-1.618, 1.618)]
                      + [[1, p, 0] for p in (-1.618, 1.618)] + [[-1, p, 0] for p in (-1.618, 1.618)]
                      + [[p, 0, 1] for p in (-1.618, 1.618)] + [[p, 0, -1] for p in (-1.618, 1.618)], dtype=np.float32))


def random_rotation(rng: np.random.Generator) -> np.ndarray:
    """A uniformly random (3, 3) rotation: the Q of a Gaussian matrix's QR decomposition with
    a positive diagonal of R, i.e. Gram-Schmidt on its columns (cheaper than LAPACK for a
    3 x 3), first column flipped when needed to make det = +1."""
    a = rng.standard_normal((3, 3))
    q0 = a[:, 0] / np.linalg.norm(a[:, 0])
    q1 = a[:, 1] - (q0 @ a[:, 1]) * q0
    q1 /= np.linalg.norm(q1)
    q2 = a[:, 2] - (q0 @ a[:, 2]) * q0 - (q1 @ a[:, 2]) * q1
    q2 /= np.linalg.norm(q2)
    if np.dot(np.cross(q0, q1), q2) < 0:
        q0 = -q0
    return np.stack([q0, q1, q2], axis=1)


def _wall_texture(rng: np.random.Generator, perimeter: float, wall_h: float) -> np.ndarray:
    """A hall wall unrolled along the perimeter (5 cm per texel): base paint, a darker
    audience band at the bottom, banners, doors and windows, ceiling in the top rows."""
    cols, rows = max(64, int(perimeter / 0.05)), max(16, int(wall_h / 0.05))
    base = rng.uniform(70, 210) * rng.uniform(0.8, 1.2, 3)
    band = int(rows * rng.uniform(0.1, 0.35))
    tex = np.empty((rows, cols, 3), np.float32)
    # Paint row-wise (numpy broadcasts a 3-vector slowly) and only above the band.
    tex[:rows - band].reshape(rows - band, -1)[:] = np.tile(base.astype(np.float32), cols)
    cv2.resize(rng.uniform(20, 200, (2, max(2, cols // 8), 3)).astype(np.float32), (cols, band), dst=tex[rows - band:], interpolation=cv2.INTER_NEAREST)
    for _ in range(int(rng.integers(6, 20))):
        w, h = int(rng.integers(10, 120)), int(rng.integers(4, max(5, rows // 2)))
        x, y = int(rng.integers(0, cols)), int(rng.integers(0, max(1, rows - h)))
        colour = rng.uniform(30, 255, 3) if rng.random() < 0.7 else np.full(3, rng.uniform(200, 255))
        cv2.rectangle(tex, (x, y), (x + w, y + h), colour.tolist(), -1)
    tex[:2] = rng.uniform(20, 90)
    return tex


def sample_world(rng: np.random.Generator, league: str = "kid") -> World:
    """Random hall, field look and lighting; people and clutter between carpet and walls."""
    spec = league_spec(league)
    u = rng.uniform
    grass = np.array([u(20, 70), u(95, 175), u(15, 75)])
    carpet_x, carpet_y = spec.length / 2 + spec.border, spec.width / 2 + spec.border
    room = (carpet_x + u(1.0, 5.0), carpet_y + u(1.0, 5.0), u(3.0, 8.0))
    elevation, azimuth = u(math.radians(35), math.radians(88)), u(-math.pi, math.pi)
    light = -np.array([math.cos(elevation) * math.cos(azimuth), math.cos(elevation) * math.sin(azimuth), math.sin(elevation)])
    world = World(
        spec=spec, grass=grass, line=np.full(3, u(205, 250)) * u(0.95, 1.05, 3), floor=u(50, 170) * u(0.8, 1.2, 3),
        texture_variant=int(rng.integers(len(STRIPE_WEIGHTS))), grass_contrast=u(0.1, 0.45), room=room,
        wall_texture=_wall_texture(rng, 4 * (room[0] + room[1]), room[2]), light_dir=light,
        ambient=u(0.5, 0.75), diffuse=u(0.25, 0.5), shadow=u(0.1, 0.45),
        gain=u(0.75, 1.25) * u(0.88, 1.12, 3), vignette=u(0.0, 0.35), noise_std=u(1.0, 5.0),
        goal_colour=np.full(3, u(215, 250)), net_colour=np.full(3, u(170, 235)),
    )
    for _ in range(int(rng.integers(2, 12))):
        x, y = _beyond_carpet(rng, spec, room, 0.3)
        pose = sample_pose(rng, "walking" if rng.random() < 0.4 else "standing")
        pose.shoulder_roll[:] = u(0.02, 0.15, 2)
        world.people.append(Humanoid(sample_person_look(rng), pose, x, y, u(-math.pi, math.pi)))
    centres, axes, halfs, colours = [], [], [], []
    for _ in range(int(rng.integers(2, 10))):  # boxes: position, size, heading, colour
        x, y = _beyond_carpet(rng, spec, room, 0.5)
        size = np.array([u(0.2, 1.6), u(0.2, 0.8), u(0.1, 1.0)])
        centres.append([x, y, size[2] / 2])
        axes.append(_rot_z(u(0, math.pi)))
        halfs.append(size / 2)
        colours.append(u(20, 230, 3))
    world.clutter = box_solids(np.array(centres), np.array(axes), np.array(halfs), np.array(colours), [1] * len(centres))
    return world


def _beyond_carpet(rng: np.random.Generator, spec: FieldSpec, room: tuple[float, float, float], wall_gap: float) -> tuple[float, float]:
    """A floor point between the carpet edge and the walls."""
    cx, cy = spec.length / 2 + spec.border, spec.width / 2 + spec.border
    while True:
        x, y = rng.uniform(-room[0] + wall_gap, room[0] - wall_gap), rng.uniform(-room[1] + wall_gap, room[1] - wall_gap)
        if abs(x) > cx + 0.2 or abs(y) > cy + 0.2:
            return x, y


# ----------------------------------------------------------------------------- rendering


@lru_cache(maxsize=4)
def _goal_geometry(league: str) -> tuple[tuple[Solid, ...], tuple[Solid, ...], np.ndarray]:
    """Colourless goal solids of a league (built once): see goal_solids."""
    spec = league_spec(league)
    r = spec.post_diameter / 2
    white = np.full(3, 255.0)
    posts, frame, net = [], [], []
    half_l, gy, gh, depth = spec.length / 2, spec.goal_width / 2 + r, spec.goal_height, spec.goal_depth
    pid = 3
    for sign in (1.0, -1.0):
        x = sign * (half_l - spec.line_width / 2)
        for y in (-gy, gy):
            posts.append(prism_solid([x, y, 0.0], [x, y, gh + r], r, white, pid))
            pid += 1
        frame.append(prism_solid([x, -gy - r, gh], [x, gy + r, gh], r, white, 1))
        xb = x + sign * depth
        thin = 0.02
        for a, b in (([xb, -gy, 0], [xb, -gy, gh]), ([xb, gy, 0], [xb, gy, gh]), ([xb, -gy, gh], [xb, gy, gh]), ([x, -gy, gh], [xb, -gy, gh]), ([x, gy, gh], [xb, gy, gh])):
            frame.append(prism_solid(a, b, thin, white, 1))
        step = 0.15
        for y in np.arange(-gy, gy + 1e-6, step):  # back and top, vertical strands
            net += [[[xb, y, 0], [xb, y, gh]], [[x, y, gh], [xb, y, gh]]]
        for z in np.arange(0.0, gh + 1e-6, step):
            net += [[[xb, -gy, z], [xb, gy, z]], [[x, -gy, z], [xb, -gy, z]], [[x, gy, z], [xb, gy, z]]]
        for t in np.arange(0.0, 1.0 + 1e-6, step / depth):
            xt = x + (xb - x) * t
            net += [[[xt, -gy, 0], [xt, -gy, gh]], [[xt, gy, 0], [xt, gy, gh]], [[xt, -gy, gh], [xt, gy, gh]]]
    return tuple(posts), tuple(frame), np.asarray(net, float)


def goal_solids(world: World) -> tuple[list[Solid], list[Solid], np.ndarray]:
    """(posts (4 solids, pid 3..6), crossbars and net frame (pid 1), net line segments
    (S, 2, 3)) of both goals, in the world's goal colour."""
    posts, frame, net = _goal_geometry(world.spec.name)

    def paint(solids: tuple[Solid, ...]) -> list[Solid]:
        return [Solid(s.verts, s.faces, s.normals, world.goal_colour, s.pid) for s in solids]

    return paint(posts), paint(frame), net


@dataclass
class Frame:
    """One frame to render: the world, the camera, the robots and the ball (None: no ball),
    motion blur as (length px, angle rad) or None."""

    world: World
    camera: Camera
    robots: list[Humanoid]
    ball: Ball | None
    blur: tuple[float, float] | None = None


@dataclass
class Rendered:
    """A drawn frame: image (H, W, 3) uint8 BGR, seg (H, W) uint8, boxes (N, 4) xyxy with
    their classes, keypoints (R, 6, 3) of the robots that got a box, in box order."""

    image: np.ndarray
    seg: np.ndarray
    boxes: np.ndarray
    box_classes: list[str]
    keypoints: np.ndarray
    robot_index: list[int]  # which Frame.robots each keypoint row belongs to


@lru_cache(maxsize=8)
def _ground_grid(width: int, height: int, hfov: float, k1: float, k2: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Undistorted normalised coordinates of the half-resolution ray grid of _ground_and_walls,
    read-only float32: (gh, gw, 2) interleaved and xn, yn (gh, gw) apart. Samples sit at pixel
    coordinates -1, 1, 3, ... (a 2x bilinear resize puts them exactly on the pixel centres,
    with one spare sample beyond every border). Cached per intrinsics: a match keeps its lens."""
    cam = Camera(width, height, hfov, (0.0, 0.0, 0.0), 0.0, 0.0, 0.0, k1, k2)
    gw, gh = -(-width // 2) + 2, -(-height // 2) + 2
    xn, yn = cam.undistorted_grid(2.0 * np.arange(gw) - 1, 2.0 * np.arange(gh) - 1)
    xn, yn = (np.ascontiguousarray(np.broadcast_to(a, (gh, gw))) for a in (xn, yn))
    grid = cv2.merge([xn, yn])
    for a in (grid, xn, yn):
        a.flags.writeable = False
    return grid, xn, yn


def _grid_band(rows: np.ndarray, gh: int, h: int) -> tuple[int, int, int, int]:
    """Ascending indices of the ray-grid rows (of gh) that matter -> (r0, r1, y0, y1): the grid
    band r0:r1 with one spare row each side, and the pixel rows y0:y1 (of h) it covers. A 2x
    resize of the band alone puts its row i on pixel row 2 r0 - 2 + i, exactly as a resize of
    the whole grid would, except on the band's first and last rows: those are spare-row
    pixels, which interpolate only between rows that do not matter."""
    r0, r1 = max(0, int(rows[0]) - 1), min(gh, int(rows[-1]) + 2)
    return r0, r1, max(0, 2 * r0 - 2), min(h, 2 * r1 - 2)


def _upsample_band(band: np.ndarray, r0: int, y0: int, y1: int, w: int) -> np.ndarray:
    """Grid band (rows r0.., gw, C) -> its bilinear 2x upsampling on pixel rows y0:y1, (y1 - y0, w, C)."""
    up = cv2.resize(band, (2 * band.shape[1], 2 * band.shape[0]), interpolation=cv2.INTER_LINEAR)
    return up[y0 - (2 * r0 - 2):y1 - (2 * r0 - 2), 2:w + 2]


def _ground_and_walls(world: World, cam: Camera) -> tuple[np.ndarray, np.ndarray]:
    """Ray-cast floor and walls: (image (H, W, 3) float32 BGR, already times the white
    balance world.gain, seg (H, W) uint8).

    The rays are cast on a half-resolution grid and the texture coordinates upsampled
    bilinearly (the pixel -> floor map is smooth; the error is a small fraction of a pixel
    footprint below the horizon). Image and masks come from the same full-resolution
    texture lookup, so they agree exactly with each other. The floor is looked up only on
    the pixel rows that can show floor, the walls only on those that can show a wall."""
    w, h = cam.width, cam.height
    grid, xn, yn = _ground_grid(w, h, cam.hfov, cam.k1, cam.k2)
    gh, gw = grid.shape[:2]
    px, py, pz = cam.position
    lx, ly, wall_h = world.room
    tex = field_texture(world.spec.name, world.texture_variant)
    inv = 1.0 / tex.res
    # The ray through (xn, yn) is m (xn, yn, 1) in the world; it meets the floor at
    # (px, py) + pz (dx, dy) / (-dz), so the texture coordinates of the hit are a homography
    # of (xn, yn) with denominator -dz (one OpenCV call for the whole grid).
    m = cam.rotation.T
    down = -m[2]
    hom = np.stack([((px - tex.x0) * inv - 0.5) * down + pz * inv * m[0], ((py - tex.y0) * inv - 0.5) * down + pz * inv * m[1], down])
    maps = cv2.perspectiveTransform(grid, hom)  # (gh, gw, 2) texel x, y
    # > 0 exactly where the ray meets the floor inside the room, i.e. before any wall; in
    # texels (the world origin sits at texel -x0 / res - 0.5). Rays at or above the horizon
    # (-dz <= 1e-6) see a wall or the ceiling.
    margin = np.minimum(lx * inv - np.abs(maps[..., 0] + (0.5 + tex.x0 * inv)), ly * inv - np.abs(maps[..., 1] + (0.5 + tex.y0 * inv)))
    margin = np.where(xn * down[0] + yn * down[1] > 1e-6 - down[2], margin, np.float32(-1.0))
    ground = cv2.resize(margin, (2 * gw, 2 * gh), interpolation=cv2.INTER_LINEAR)[2:h + 2, 2:w + 2] > 0

    # Every pixel outside the floor rows shows a wall (see _grid_band), so the image is
    # filled there by the walls below.
    image = np.empty((h, w, 3), np.float32)
    seg = np.zeros((h, w), np.uint8)
    floor_rows = np.nonzero(margin.max(axis=1) > 0)[0]
    if len(floor_rows):
        r0, r1, y0, y1 = _grid_band(floor_rows, gh, h)
        looked = cv2.remap(tex.texels, _upsample_band(maps[r0:r1], r0, y0, y1, w), None, cv2.INTER_LINEAR,
                           borderMode=cv2.BORDER_CONSTANT, borderValue=(128, 0, 0, 0))
        # colour = grass * shade * g + line * l + floor * (1 - g - l) with the grass shade
        # 1 + k (raw / 255 - 0.5): linear in the channels (shade premultiplied), one 3x4 affine
        # transform that also applies the white balance (it commutes with everything up to the
        # vignette, so every colour of the frame is drawn already balanced).
        k = world.grass_contrast
        g, ln, fl = world.grass / 255, world.line / 255, world.floor
        mix = np.stack([g * k, g * (1 - k / 2) - fl / 255, ln - fl / 255, fl], axis=1) * world.gain[:, None]
        # (OpenCV's 3 -> 3 channel transform is several times faster than its 4 -> 3 one.)
        cv2.transform(cv2.cvtColor(looked, cv2.COLOR_BGRA2BGR).astype(np.float32), mix.astype(np.float32), dst=image[y0:y1])
        # seg: 1 where the carpet covers more than half the pixel, 2 where the lines do.
        _, carpet = cv2.threshold(cv2.extractChannel(looked, 3), 127, 1, cv2.THRESH_BINARY)
        _, lines = cv2.threshold(cv2.extractChannel(looked, 2), 127, 1, cv2.THRESH_BINARY)
        cv2.add(carpet, lines, dst=seg[y0:y1])
        np.multiply(seg, ground, out=seg)

    wall_rows = np.nonzero(margin.min(axis=1) <= 0)[0]
    if len(wall_rows):
        r0, r1, y0, y1 = _grid_band(wall_rows, gh, h)
        sx, sy, sz = cv2.split(cv2.transform(grid[r0:r1], m.astype(np.float32)))  # ray directions
        with np.errstate(divide="ignore", invalid="ignore"):
            tx = (np.copysign(lx, sx) - px) / sx
            ty = (np.copysign(ly, sy) - py) / sy
        tw = np.minimum(np.minimum(tx, ty), 4 * (lx + ly))
        wx, wy, wz = px + tw * sx, py + tw * sy, pz + tw * sz
        # Along-wall coordinate: x + y runs continuously round the corners; the y walls are
        # shifted by a perimeter so that opposite walls show different parts of the strip.
        along = wx + wy + np.where(tx < ty, 0.0, 2 * (lx + ly))
        wt = world.wall_texture
        wmx = ((along + (lx + ly)) * (wt.shape[1] / (4 * (lx + ly))) - 0.5).astype(np.float32)
        wmy = np.clip((wall_h - wz) * (wt.shape[0] / wall_h) - 0.5, -1, wt.shape[0]).astype(np.float32)
        walls = cv2.multiply(cv2.remap(wt, wmx, wmy, cv2.INTER_LINEAR, borderMode=cv2.BORDER_REPLICATE), tuple(world.gain.tolist()) + (0.0,))
        cv2.copyTo(_upsample_band(walls, r0, y0, y1, w), np.logical_not(ground[y0:y1]).view(np.uint8), image[y0:y1])
    return image, seg


_CIRCLE12 = np.stack([np.cos(np.arange(12) * math.pi / 6), np.sin(np.arange(12) * math.pi / 6), np.zeros(12)], axis=1)  # unit circle in z = 0


def _shadows(image: np.ndarray, seg: np.ndarray, cam: Camera, world: World, solids: list[Solid], ball: Ball | None) -> None:
    """Darken image (H, W, 3) float32 in place where the light's projection of the solids and
    the ball lands on the carpet (seg (H, W) > 0)."""
    light = world.light_dir
    polys = [s.verts for s in solids]
    if ball is not None:
        polys.append(ball.position + (world.spec.ball_diameter / 2) * _CIRCLE12)
    if not polys:
        return
    verts = np.concatenate(polys)
    ground = verts - (verts[:, 2:3] / light[2]) * light[None, :]
    ground[:, 2] = 0.0
    uv, z = cam.project(ground)
    h, w = image.shape[:2]
    starts = np.cumsum([0] + [len(p) for p in polys])
    pts = np.round(np.nan_to_num(uv - 0.5, nan=0.0) * 16).clip(-2**28, 2**28).astype(np.int32)
    mask = np.zeros((h, w), np.uint8)
    for k in np.nonzero(_drawable(uv, z, starts[:-1], w, h))[0].tolist():
        cv2.fillConvexPoly(mask, cv2.convexHull(pts[starts[k]:starts[k + 1]]), 255, cv2.LINE_8, 4)
    rows = np.nonzero(mask.any(axis=1))[0]
    if not len(rows):
        return
    k = max(3, int(w / 160) | 1)
    # The shadowed box: the mask's rows (the soft edge is not carried beyond them) and its
    # columns widened by the blur radius.
    cols = np.nonzero(mask[rows[0]:rows[-1] + 1].any(axis=0))[0]
    r0, r1, c0, c1 = rows[0], rows[-1] + 1, max(0, cols[0] - k // 2), min(w, cols[-1] + 1 + k // 2)
    soft = cv2.blur(mask, (k, k))[r0:r1, c0:c1]
    soft[seg[r0:r1, c0:c1] == 0] = 0  # shadows land on the carpet only
    keep = (1.0 - np.arange(256, dtype=np.float32) * np.float32(world.shadow / 255.0))  # per soft value
    box = image[r0:r1, c0:c1]
    cv2.multiply(box, cv2.LUT(cv2.cvtColor(soft, cv2.COLOR_GRAY2BGR), keep), dst=box)


def _draw_ball(image: np.ndarray, idbuf: np.ndarray, cam: Camera, world: World, ball: Ball, pid: int) -> None:
    """Per-pixel shaded sphere with 12 dark patches, anti-aliased rim."""
    radius = world.spec.ball_diameter / 2
    pts = np.stack([ball.position, ball.position + radius * cam.rotation[0]])
    uv, z = cam.project(pts)
    if z[0] <= NEAR + radius:
        return
    (uc, vc), rp = uv[0], float(np.linalg.norm(uv[1] - uv[0]))
    h, w = idbuf.shape
    x0, x1 = max(0, int(uc - rp - 1)), min(w, int(uc + rp + 2))
    y0, y1 = max(0, int(vc - rp - 1)), min(h, int(vc + rp + 2))
    if x0 >= x1 or y0 >= y1 or rp < 0.3:
        return
    gx = ((np.arange(x0, x1, dtype=np.float32) + 0.5) - uc) / rp
    gy = ((np.arange(y0, y1, dtype=np.float32) + 0.5) - vc) / rp
    d2 = gx[None, :] ** 2 + gy[:, None] ** 2
    alpha = np.clip((1 - np.sqrt(d2)) * rp + 0.5, 0, 1)
    nz = -np.sqrt(np.maximum(0, 1 - d2))
    n_cam = np.stack([np.broadcast_to(gx[None, :], d2.shape), np.broadcast_to(gy[:, None], d2.shape), nz], axis=-1)
    n_world = n_cam @ cam.rotation.astype(np.float32)
    n_ball = n_world @ ball.orientation.astype(np.float32)
    patch = (n_ball @ _ICO.T).max(axis=-1) > 0.93
    lambert = np.maximum(0, -(n_world @ world.light_dir.astype(np.float32)))
    shade = world.ambient + world.diffuse * 1.3 * lambert
    colour = np.where(patch[..., None], (ball.patch * world.gain).astype(np.float32), (ball.base * world.gain).astype(np.float32)) * shade[..., None]
    a = alpha[..., None]
    region = image[y0:y1, x0:x1]
    region += a * (colour - region)
    idbuf[y0:y1, x0:x1][d2 < 1] = pid


@lru_cache(maxsize=8)
def _net_pieces(league: str, sign: float) -> np.ndarray:
    """The net strands of the goal at x * sign > 0, split into ~0.3 m pieces so that lens
    distortion bends them: (2 P, 3) world points, piece p from row 2 p to row 2 p + 1."""
    net = _goal_geometry(league)[2]
    net = net[net[:, 0, 0] * sign > 0]
    t = np.linspace(0, 1, 5)
    pts = net[:, :1] + (net[:, 1:] - net[:, :1]) * t[None, :, None]
    return np.stack([pts[:, :-1], pts[:, 1:]], axis=2).reshape(-1, 3)


def _draw_net(image: np.ndarray, cam: Camera, world: World, pieces: np.ndarray) -> None:
    """Draw net pieces (2 P, 3) (see _net_pieces) as 1-pixel lines in the net colour."""
    uv, _ = cam.project(pieces)
    a, b = uv[0::2], uv[1::2]
    h, w = image.shape[:2]
    # (nan, behind the camera, fails every comparison)
    inside = (np.maximum(a[:, 0], b[:, 0]) > 0) & (np.minimum(a[:, 0], b[:, 0]) < w) & (np.maximum(a[:, 1], b[:, 1]) > 0) & (np.minimum(a[:, 1], b[:, 1]) < h)
    if inside.any():
        lines = np.round((uv.reshape(-1, 2, 2)[inside] - 0.5) * 16).astype(np.int32)
        cv2.polylines(image, list(lines), False, (world.net_colour * world.gain * world.ambient * 1.2).tolist(), 1, cv2.LINE_8, 4)


def _drawable(uv: np.ndarray, z: np.ndarray, starts: np.ndarray, w: int, h: int) -> np.ndarray:
    """Per polygon (vertices uv (V, 2) pixels and depths z (V,), polygon k starting at vertex
    starts[k]): (K,) bool, all vertices beyond the near plane and the bounding box touching
    the w x h image."""
    lo, hi = np.minimum.reduceat(uv, starts, axis=0), np.maximum.reduceat(uv, starts, axis=0)
    with np.errstate(invalid="ignore"):  # uv is nan behind the camera; those fail the depth test
        touches = (hi[:, 0] >= 0) & (hi[:, 1] >= 0) & (lo[:, 0] <= w) & (lo[:, 1] <= h)
    return (np.minimum.reduceat(z, starts) > NEAR) & touches


@dataclass
class _Projected:
    """All solids of a frame projected at once. Vertex arrays: verts (V, 3) world, uv (V, 2)
    pixels (nan behind the camera), z (V,) depth, pts (V, 2) int32 OpenCV points (4 fractional
    bits); solid k owns vertices vstart[k]:vstart[k + 1] and faces fstart[k]:fstart[k + 1].
    Per solid (lists, for the Python drawing loop): depth_mean, depth_min, drawable. Per face:
    facing the camera (list), shaded and white-balanced BGR colour (F, 3), polygon (F, 4, 2)
    int32."""

    verts: np.ndarray
    uv: np.ndarray
    z: np.ndarray
    pts: np.ndarray
    vstart: list[int]
    fstart: list[int]
    depth_mean: list[float]
    depth_min: list[float]
    drawable: list[bool]
    facing: list[bool]
    colours: np.ndarray  # (F, 3) float64
    polys: np.ndarray


def _project_solids(solids: list[Solid], cam: Camera, world: World) -> _Projected:
    """Project and shade all solids at once (see _Projected)."""
    nv, nf = [len(s.verts) for s in solids], [len(s.faces) for s in solids]
    vstart, fstart = np.cumsum([0] + nv), np.cumsum([0] + nf)
    verts = np.concatenate([s.verts for s in solids])
    uv, z = cam.project(verts)
    pts = np.round(np.nan_to_num(uv - 0.5, nan=-1e5) * 16).clip(-2**28, 2**28).astype(np.int32)
    faces = np.concatenate([s.faces for s in solids]) + np.repeat(vstart[:-1], nf)[:, None]
    normals = np.concatenate([s.normals for s in solids])
    # Faces are planar: any of their vertices tells on which side of the face the camera is.
    facing = np.einsum("fi,fi->f", np.asarray(cam.position)[None] - verts[faces[:, 0]], normals) > 0
    light = world.ambient + world.diffuse * np.maximum(0, -(normals @ world.light_dir)) + 0.08 * np.maximum(0, normals[:, 2])
    colours = np.repeat(np.array([s.colour for s in solids], float) * world.gain, nf, axis=0) * light[:, None]
    starts = vstart[:-1]
    depth_mean = (np.add.reduceat(z, starts) / np.diff(vstart)).tolist()
    depth_min = np.minimum.reduceat(z, starts).tolist()
    drawable = _drawable(uv, z, starts, cam.width, cam.height).tolist()
    return _Projected(verts=verts, uv=uv, z=z, pts=pts, vstart=vstart.tolist(), fstart=fstart.tolist(), depth_mean=depth_mean,
                      depth_min=depth_min, drawable=drawable, facing=facing.tolist(), colours=colours, polys=pts[faces])


def _region(points_uv: np.ndarray, pad: float, w: int, h: int) -> tuple[int, int, int, int] | None:
    """Pixel window (x0, y0, x1, y1) around the finite points, padded, clipped to the image."""
    p = points_uv[np.isfinite(points_uv).all(axis=1)]
    if not len(p):
        return None
    x0, y0 = np.floor(p.min(axis=0) - pad).astype(int)
    x1, y1 = np.ceil(p.max(axis=0) + pad).astype(int)
    x0, y0, x1, y1 = max(0, x0), max(0, y0), min(w, x1), min(h, y1)
    return (x0, y0, x1, y1) if x0 < x1 and y0 < y1 else None


def _visible_box(idbuf: np.ndarray, lo: int, hi: int, region: tuple[int, int, int, int]) -> list[float] | None:
    """xyxy box of the id-buffer pixels with ids in [lo, hi] inside region (None when fewer
    than MIN_VISIBLE_PIXELS); the box spans whole pixels, so x1 = last column + 1."""
    x0, y0, x1, y1 = region
    sub = idbuf[y0:y1, x0:x1]
    hit = (sub >= lo) & (sub <= hi)
    if hit.sum() < MIN_VISIBLE_PIXELS:
        return None
    cols, rows = np.nonzero(hit.any(axis=0))[0], np.nonzero(hit.any(axis=1))[0]
    return [float(x0 + cols[0]), float(y0 + rows[0]), float(x0 + cols[-1] + 1), float(y0 + rows[-1] + 1)]


MAX_ROBOTS = 10  # robot parts use ids 10..129 of the uint8 id buffer
_LINE_CAP = np.array([2] + [1] * 255, np.uint8)  # per id: the highest seg class left where it is drawn


def render_frame(frame: Frame, rng: np.random.Generator) -> Rendered:
    """Draw one frame and derive its labels (see the module docstring for the rules); rng
    only draws the sensor noise."""
    if len(frame.robots) > MAX_ROBOTS:
        raise SynthError(f"at most {MAX_ROBOTS} robots per frame, got {len(frame.robots)}")
    world, cam = frame.world, frame.camera
    h, w = cam.height, cam.width
    image, seg = _ground_and_walls(world, cam)

    # Humanoids as 12 boxes each: robots get ids 10 + 12 r + part.
    bodies = list(frame.robots) + list(world.people)
    body_solids: list[Solid] = []
    if bodies:
        centres, axes, halfs, keypoints_world = humanoids_geometry(bodies)
        pids = [10 + 12 * i + p for i in range(len(frame.robots)) for p in range(12)] + [1] * (12 * len(world.people))
        colours = np.concatenate([b.look.colours for b in bodies])
        body_solids = box_solids(centres.reshape(-1, 3), axes.reshape(-1, 3, 3), halfs.reshape(-1, 3), colours, pids)
    robot_solids = [body_solids[12 * i:12 * i + 12] for i in range(len(frame.robots))]
    people_solids = [body_solids[12 * i:12 * i + 12] for i in range(len(frame.robots), len(bodies))]
    posts, goal_frame, _ = world.goals
    _shadows(image, seg, cam, world, body_solids[:12 * len(frame.robots)] + posts, frame.ball)

    # Draw groups: (solids, ids). Robots, posts, the ball keep their label ids; every other
    # object gets its own id from 130 on, so that occlusion tests can tell objects apart.
    groups: list[tuple[list[Solid], list[int]]] = [(g, [s.pid for s in g]) for g in robot_solids]
    groups += [([p], [p.pid]) for p in posts]
    others = people_solids + [[c] for c in world.clutter] + [goal_frame]
    groups += [(g, [min(255, 130 + k)] * len(g)) for k, g in enumerate(others)]
    all_solids = [s for g, _ in groups for s in g]
    ids = [pid for _, g_ids in groups for pid in g_ids]
    proj = _project_solids(all_solids, cam, world)
    uv, z, vstart = proj.uv, proj.z, proj.vstart
    origin = np.asarray(cam.position)

    objects = []  # (distance, kind, payload), drawn far to near
    first = np.cumsum([0] + [len(g) for g, _ in groups])  # solid indices of each group
    gv = [vstart[k] for k in first]
    centres = np.add.reduceat(proj.verts, gv[:-1], axis=0) / np.diff(gv)[:, None]
    for i, dist in enumerate(np.linalg.norm(centres - origin, axis=1).tolist()):
        objects.append((dist, "solids", range(first[i], first[i + 1])))
    if frame.ball is not None:
        objects.append((float(np.linalg.norm(frame.ball.position - origin)), "ball", None))
    for sign in (1.0, -1.0):
        back = np.array([sign * (world.spec.length / 2 + world.spec.goal_depth), 0.0, world.spec.goal_height / 2])
        objects.append((float(np.linalg.norm(back - origin)), "net", _net_pieces(world.spec.name, sign)))
    objects.sort(key=lambda o: -o[0])

    idbuf = np.zeros((h, w), np.uint8)
    rank = [0] * 256  # drawing order per id, to tell nearer occluders
    depth_mean, drawable, facing, colours, polys, pts, fstart = proj.depth_mean, proj.drawable, proj.facing, proj.colours, proj.polys, proj.pts, proj.fstart
    for order_i, (_, kind, payload) in enumerate(objects):
        if kind == "ball":
            rank[2] = order_i
            _draw_ball(image, idbuf, cam, world, frame.ball, 2)
        elif kind == "net":
            _draw_net(image, cam, world, payload)
        else:
            for k in sorted(payload, key=lambda k: -depth_mean[k]):  # far parts first
                rank[ids[k]] = order_i
                if not drawable[k]:
                    continue
                cv2.fillConvexPoly(idbuf, cv2.convexHull(pts[vstart[k]:vstart[k + 1]]), ids[k], cv2.LINE_8, 4)
                for f in range(fstart[k], fstart[k + 1]):
                    if facing[f]:
                        cv2.fillConvexPoly(image, polys[f], colours[f].tolist(), cv2.LINE_8, 4)

    # Lines hidden by a standing object become field; people and clutter stand off the carpet.
    cv2.min(seg, cv2.LUT(idbuf, _LINE_CAP), dst=seg)
    boxes, classes = [], []

    def visible_box(lo: int, hi: int, points_uv: np.ndarray, pad: float) -> list[float] | None:
        region = _region(points_uv, pad, w, h)
        return None if region is None else _visible_box(idbuf, lo, hi, region)

    if frame.ball is not None:
        r = world.spec.ball_diameter / 2
        buv, _ = cam.project(frame.ball.position[None] + r * np.concatenate([np.eye(3), -np.eye(3)]) * 1.5)
        box = visible_box(2, 2, buv, 3)
        if box:
            boxes.append(box)
            classes.append("ball")
    for j, post in enumerate(posts):
        k = first[len(robot_solids) + j]
        if proj.depth_min[k] <= NEAR:
            continue
        box = visible_box(post.pid, post.pid, uv[vstart[k]:vstart[k + 1]], 2)
        if box:
            boxes.append(box)
            classes.append("goalpost")
    keypoints, robot_index = [], []
    if robot_solids:  # every robot's keypoints in one projection, as lists for the loop below
        kuv_all, kz_all = cam.project(keypoints_world[:len(robot_solids)].reshape(-1, 3))
        kuv_all, kz_all = kuv_all.reshape(-1, 6, 2).tolist(), kz_all.reshape(-1, 6).tolist()
    for i in range(len(robot_solids)):
        lo, hi = 10 + 12 * i, 10 + 12 * i + 11
        box = visible_box(lo, hi, uv[vstart[first[i]]:vstart[first[i + 1]]], 2)
        if not box:
            continue
        boxes.append(box)
        classes.append("robot")
        robot_index.append(i)
        kuv, kz = kuv_all[i], kz_all[i]
        kps = np.zeros((6, 3), np.float32)
        own_rank = rank[lo]
        for k in range(6):
            x, y = kuv[k]
            if not (kz[k] > NEAR and 0 <= x < w and 0 <= y < h):
                continue
            shown = int(idbuf[int(y), int(x)])
            if lo <= shown <= hi:
                v = 2 if shown - lo in KEYPOINT_VISIBLE_PARTS[k] else 1
            elif shown != 0 and rank[shown] > own_rank:
                continue  # a nearer object hides it
            else:
                v = 2  # the rim of its own part: nothing nearer covers it
            kps[k] = (x, y, v)
        keypoints.append(kps)

    image = _finish(image, world, cam, frame.blur, rng)
    return Rendered(
        image=image, seg=seg,
        boxes=np.asarray(boxes, np.float32).reshape(-1, 4), box_classes=classes,
        keypoints=np.asarray(keypoints, np.float32).reshape(-1, 6, 3), robot_index=robot_index,
    )


@lru_cache(maxsize=8)
def _radial_map(w: int, h: int) -> np.ndarray:
    """(h, w) float32 squared distance of each pixel centre from the image centre, in units of
    half the image width (the vignetting profile; cached per size)."""
    x = (np.arange(w, dtype=np.float32) + 0.5 - w / 2) / (w / 2)
    y = (np.arange(h, dtype=np.float32) + 0.5 - h / 2) / (w / 2)
    return x[None, :] ** 2 + y[:, None] ** 2


_NOISE_CHUNK = 1 << 20
_NOISE_UNIT = 25  # noise bank values are int8 in units of 1/25 standard deviation (range +-5 sd)


@lru_cache(maxsize=64)
def _noise_chunk(index: int) -> np.ndarray:
    """Chunk `index` of the noise bank: _NOISE_CHUNK int8 values, seeded Gaussian times _NOISE_UNIT."""
    normal = np.random.default_rng([1234, index]).standard_normal(_NOISE_CHUNK)
    return np.clip(np.round(normal * _NOISE_UNIT), -127, 127).astype(np.int8)


@lru_cache(maxsize=4)
def _noise_bank(chunks: int) -> np.ndarray:
    """The first `chunks` noise chunks end to end, (chunks * _NOISE_CHUNK,) int8."""
    return np.concatenate([_noise_chunk(i) for i in range(chunks)])


def _sensor_noise(n: int, rng: np.random.Generator) -> np.ndarray:
    """n unit Gaussian values times _NOISE_UNIT, int8: a random window of a fixed bank
    (drawing fresh normals for every pixel costs more than the rest of the frame; int8 keeps
    the bank a quarter of the memory traffic of float32, with steps of 1/25 sd). The bank is
    made of seeded chunks, so its content never depends on which sizes were asked for before."""
    bank = _noise_bank(max(4, -(-n // _NOISE_CHUNK) + 1))
    start = int(rng.integers(0, len(bank) - n))
    return bank[start:start + n]


def _finish(image: np.ndarray, world: World, cam: Camera, blur: tuple[float, float] | None, rng: np.random.Generator) -> np.ndarray:
    """Motion blur, vignetting, sensor noise: (H, W, 3) float32 BGR, white-balanced -> uint8 BGR."""
    if blur is not None and blur[0] >= 1.5:
        length, angle = blur
        k = int(math.ceil(length)) | 1
        kernel = np.zeros((k, k), np.float32)
        c = k // 2
        dxl, dyl = math.cos(angle) * length / 2, math.sin(angle) * length / 2
        cv2.line(kernel, (int(round((c - dxl) * 16)), int(round((c - dyl) * 16))), (int(round((c + dxl) * 16)), int(round((c + dyl) * 16))), 1.0, 1, cv2.LINE_AA, 4)
        kernel /= kernel.sum()
        image = cv2.filter2D(image, -1, kernel, borderType=cv2.BORDER_REFLECT)
    h, w = image.shape[:2]
    if world.vignette > 0.02:  # (the white balance is already in every drawn colour)
        radial = _radial_map(w, h)
        cv2.multiply(image, cv2.cvtColor(cv2.addWeighted(radial, -world.vignette, radial, 0.0, 1.0), cv2.COLOR_GRAY2BGR), dst=image)
    noise = _sensor_noise(image.size, rng).reshape(image.shape)
    cv2.addWeighted(image, 1.0, noise, world.noise_std / _NOISE_UNIT, 0.0, dst=image, dtype=cv2.CV_32F)
    return cv2.convertScaleAbs(image)  # noise below 0 folds back to a small positive value


# ----------------------------------------------------------------------------- random scenes


def sample_camera(rng: np.random.Generator, spec: FieldSpec, width: int, height: int) -> Camera:
    """A robot's head camera somewhere on the carpet, looking down at the field."""
    u = rng.uniform
    hfov = math.radians(u(55, 95))
    k1 = u(-0.22, 0.0) if hfov > math.radians(70) else u(-0.06, 0.02)
    k2 = u(-0.02, 0.02) if k1 else 0.0
    cam = Camera(width, height, hfov, (u(-spec.length / 2, spec.length / 2), u(-spec.width / 2 - 0.3, spec.width / 2 + 0.3), u(*spec.camera_height)),
                 yaw=u(-math.pi, math.pi), pitch=u(0.12, 0.85), roll=rng.normal(0, 0.03), k1=k1, k2=k2)
    # Keep the distortion monotonic well beyond the image corner.
    corner = math.hypot(width / 2, height / 2) / cam.fx
    while math.isfinite(cam._radial_limit[0]) and cam._radial_limit[0] < 1.25 * corner:
        cam = Camera(width, height, hfov, cam.position, cam.yaw, cam.pitch, cam.roll, cam.k1 / 2, cam.k2 / 2)
    return cam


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


def sample_ball(rng: np.random.Generator, position: np.ndarray) -> Ball:
    base = np.full(3, rng.uniform(215, 250))
    patch = np.full(3, rng.uniform(10, 50)) if rng.random() < 0.8 else rng.uniform(20, 200, 3)
    return Ball(np.asarray(position, float), random_rotation(rng), base, patch)


def to_sample(frame: Frame, rendered: Rendered, group: str = "", image_id: str = "", source: str = "synthetic") -> Sample:
    return Sample(
        image=rendered.image, source=source, image_id=image_id, group=group,
        boxes=rendered.boxes, box_classes=rendered.box_classes, det_labelled=frozenset(DETECTION_CLASSES),
        keypoints=rendered.keypoints, seg=rendered.seg, valid=None,
        meta={"camera": frame.camera.to_dict(), "league": frame.world.spec.name},
    )


def render_scene(rng: np.random.Generator, width: int = 640, height: int = 480, league: str = "kid", group: str = "") -> Sample:
    """One random labelled scene (see the module docstring); deterministic in the rng state."""
    if width < 16 or height < 16:
        raise SynthError(f"image size {width}x{height} is too small (at least 16x16)")
    frame = sample_frame(rng, width, height, league)
    return to_sample(frame, render_frame(frame, rng), group=group)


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


# ----------------------------------------------------------------------------- datasets

CATEGORY_IDS = {name: i + 1 for i, name in enumerate(DETECTION_CLASSES)}
ANNOTATIONS_FILE = "annotations.json"
COMPLETE_FILE = "COMPLETE"  # written last: a folder without it was not finished


def coco_categories() -> list[dict]:
    """COCO categories ball, goalpost, robot; robot carries the keypoints and the 1-based skeleton."""
    cats = [{"id": CATEGORY_IDS[name], "name": name, "supercategory": "robocup"} for name in DETECTION_CLASSES]
    robot = cats[CATEGORY_IDS["robot"] - 1]
    robot["keypoints"] = list(KEYPOINT_NAMES)
    robot["skeleton"] = [[a + 1, b + 1] for a, b in SKELETON]
    return cats


def coco_annotations(sample: Sample, image_id: int, first_id: int) -> list[dict]:
    """The COCO annotations of one sample: bbox [x, y, w, h], robots with flat keypoints
    [x, y, v] * 6 (in the order of the sample's robot boxes)."""
    anns, robot = [], 0
    for box, cls in zip(sample.boxes, sample.box_classes):
        x0, y0, x1, y1 = (float(v) for v in box)
        ann = {
            "id": first_id + len(anns), "image_id": image_id, "category_id": CATEGORY_IDS[cls],
            "bbox": [round(x0, 3), round(y0, 3), round(x1 - x0, 3), round(y1 - y0, 3)],
            "area": round((x1 - x0) * (y1 - y0), 3), "iscrowd": 0,
        }
        if cls == "robot":
            kps = sample.keypoints[robot]
            robot += 1
            ann["keypoints"] = [round(float(v), 3) if j % 3 < 2 else int(v) for j, v in enumerate(kps.reshape(-1))]
            ann["num_keypoints"] = int((kps[:, 2] > 0).sum())
        anns.append(ann)
    return anns


class SyntheticSource(Sequence):
    """`count` scenes rendered on demand: item i is render_scene(default_rng([seed, i]))
    every time it is asked for (nothing is kept), so a training run can draw as many fresh,
    reproducible scenes as it likes. Slicing gives another lazy SyntheticSource."""

    def __init__(self, count: int, seed: int = 0, width: int = 640, height: int = 480, league: str = "kid", _indices: range | None = None):
        if count < 0:
            raise SynthError(f"count must be >= 0, got {count}")
        league_spec(league)
        if width < 16 or height < 16:
            raise SynthError(f"image size {width}x{height} is too small (at least 16x16)")
        self.count, self.seed, self.width, self.height, self.league = count, seed, width, height, league
        self.indices = range(count) if _indices is None else _indices

    def __len__(self) -> int:
        return len(self.indices)

    def __getitem__(self, item):
        if isinstance(item, slice):
            return SyntheticSource(self.count, self.seed, self.width, self.height, self.league, self.indices[item])
        i = self.indices[item]
        sample = render_scene(np.random.default_rng([self.seed, i]), self.width, self.height, self.league, group=f"synth:{self.seed}:{i}")
        sample.image_id = f"{i:06d}"
        return sample

    def __iter__(self) -> Iterator[Sample]:
        for k in range(len(self)):
            yield self[k]


def write_dataset(out_dir: str | Path, count: int, seed: int, width: int = 640, height: int = 480, progress: bool = True,
                  league: str = "kid", quality: int = 92, overwrite: bool = False) -> Path:
    """Render `count` scenes into out_dir: images/NNNNNN.jpg, masks/NNNNNN.png (index PNG,
    vocab.SEGMENTATION_CLASSES values) and annotations.json (COCO: bbox [x, y, w, h], robot
    keypoints; each image entry also names its mask file and group). Image i is the same
    scene as SyntheticSource(count, seed, ...)[i]. Returns the annotation file's path."""
    out = Path(out_dir)
    if out.exists() and (not out.is_dir() or any(out.iterdir())):
        if not overwrite:
            raise SynthError(f"{out} already exists and is not empty (pass overwrite=True / --overwrite to replace a dataset written by synth)")
        if not (out / ANNOTATIONS_FILE).is_file():
            raise SynthError(f"{out}: not a dataset written by `unified-net synth` (no {ANNOTATIONS_FILE}); not replacing it, choose another --out")
    if not 1 <= quality <= 100:
        raise SynthError(f"JPEG quality must lie in 1..100, got {quality}")
    source = SyntheticSource(count, seed, width, height, league)
    # Rendered into a temporary folder beside `out` and renamed over it at the end, so the
    # folder is complete or absent (or the previous dataset), never images of one seed under
    # the labels of another.
    with staged(out) as tmp:
        (tmp / "images").mkdir(parents=True)
        (tmp / "masks").mkdir()
        images, annotations = [], []
        for i, sample in enumerate(tqdm(source, total=len(source), desc="rendering", unit="img", disable=None if progress else True)):
            name = f"{i:06d}"
            if not cv2.imwrite(str(tmp / "images" / f"{name}.jpg"), sample.image, [cv2.IMWRITE_JPEG_QUALITY, quality]):
                raise SynthError(f"{out / 'images' / (name + '.jpg')}: could not write the image")
            if not cv2.imwrite(str(tmp / "masks" / f"{name}.png"), sample.seg):
                raise SynthError(f"{out / 'masks' / (name + '.png')}: could not write the mask")
            images.append({"id": i + 1, "file_name": f"{name}.jpg", "mask_file": f"{name}.png", "width": width, "height": height, "group": sample.group, "camera": sample.meta["camera"]})
            annotations += coco_annotations(sample, i + 1, len(annotations) + 1)
        info = {"description": "unified-net synthetic RoboCup scenes", "seed": seed, "count": count, "league": league, "width": width, "height": height,
                "images_dir": "images", "masks_dir": "masks", "segmentation_classes": ["background", "field", "lines"]}
        (tmp / ANNOTATIONS_FILE).write_text(json.dumps({"info": info, "images": images, "categories": coco_categories(), "annotations": annotations}))
        (tmp / COMPLETE_FILE).write_text(json.dumps({"images": count}) + "\n")
    return out / ANNOTATIONS_FILE


def _generate_options(cfg: SourceConfig) -> dict:
    allowed = {"count", "seed", "width", "height", "league"}
    unknown = sorted(set(cfg.options) - allowed)
    if unknown:
        raise SynthError(f"source synthetic:{cfg.path}: unknown option(s) {', '.join(unknown)} (known: {', '.join(sorted(allowed))})")
    if "count" not in cfg.options:
        raise SynthError(f"source synthetic:{cfg.path}: options.count (how many scenes) is required")
    opts = dict(cfg.options)
    for key in ("count", "seed", "width", "height"):
        if key in opts and not isinstance(opts[key], int):
            raise SynthError(f"source synthetic:{cfg.path}: options.{key} must be an integer, got {opts[key]!r}")
    return opts


def load_synthetic(cfg: SourceConfig) -> Sequence[Sample]:
    """A synthetic source. cfg.path "generate": scenes rendered on the fly, options count
    (required), seed, width, height, league -> a lazy SyntheticSource. Otherwise cfg.path
    is a folder written by write_dataset -> the decoded samples (cfg.limit applies)."""
    if cfg.path == "generate":
        source = SyntheticSource(**_generate_options(cfg))
        return source if cfg.limit is None else source[: cfg.limit]
    if cfg.options:
        raise SynthError(f"source synthetic:{cfg.path}: a dataset folder takes no options, got {', '.join(sorted(cfg.options))}")
    folder = Path(cfg.path)
    ann_path = folder / ANNOTATIONS_FILE
    if not folder.is_dir():
        raise SynthError(f"{folder}: synthetic dataset folder not found (or use path: generate)")
    if not ann_path.is_file():
        raise SynthError(f"{ann_path}: not found; {folder} is not a folder written by `unified-net synth --out`")
    if not (folder / COMPLETE_FILE).is_file():
        raise SynthError(f"{folder}: incomplete synthetic dataset (no {COMPLETE_FILE} marker: its writing was interrupted); render it again with `unified-net synth --out {folder} --overwrite`")
    try:
        data = json.loads(ann_path.read_text())
        images, annotations, categories = data["images"], data["annotations"], data["categories"]
    except json.JSONDecodeError as err:
        raise SynthError(f"{ann_path}: not valid JSON ({err})") from None
    except (KeyError, TypeError):
        raise SynthError(f"{ann_path}: needs 'images', 'annotations' and 'categories' lists") from None
    if not images:
        raise SynthError(f"{ann_path}: the annotation file lists no images")
    names = {c["id"]: c["name"] for c in categories}
    bad = sorted(set(names.values()) - set(DETECTION_CLASSES))
    if bad:
        raise SynthError(f"{ann_path}: unknown categories {bad}")
    by_image: dict[int, list[dict]] = {}
    for ann in annotations:
        by_image.setdefault(ann["image_id"], []).append(ann)
    if cfg.limit is not None:
        images = images[: cfg.limit]
    name = cfg.name or folder.name
    samples = []
    for im in images:
        image_path, mask_path = folder / "images" / im["file_name"], folder / "masks" / im["mask_file"]
        image = cv2.imread(str(image_path), cv2.IMREAD_COLOR)
        if image is None:
            raise SynthError(f"{image_path}: missing or not a decodable image (listed in {ann_path})")
        seg = cv2.imread(str(mask_path), cv2.IMREAD_UNCHANGED)
        if seg is None or seg.ndim != 2 or seg.shape != image.shape[:2] or seg.max(initial=0) > 2:
            raise SynthError(f"{mask_path}: missing, unreadable, not a single-channel {image.shape[1]}x{image.shape[0]} index mask, or values above 2")
        boxes, classes, keypoints = [], [], []
        for ann in by_image.get(im["id"], []):
            x, y, w, h = ann["bbox"]
            boxes.append([x, y, x + w, y + h])
            classes.append(names[ann["category_id"]])
            if classes[-1] == "robot":
                kps = np.asarray(ann.get("keypoints", []), np.float32)
                if kps.size != 3 * len(KEYPOINT_NAMES):
                    raise SynthError(f"{ann_path}: annotation {ann['id']} has {kps.size // 3} keypoints, expected {len(KEYPOINT_NAMES)}")
                keypoints.append(kps.reshape(-1, 3))
        samples.append(Sample(
            image=image, source=name, image_id=Path(im["file_name"]).stem, group=im.get("group", im["file_name"]),
            boxes=np.asarray(boxes, np.float32).reshape(-1, 4), box_classes=classes, det_labelled=frozenset(DETECTION_CLASSES),
            keypoints=np.asarray(keypoints, np.float32).reshape(-1, len(KEYPOINT_NAMES), 3), seg=seg, valid=None,
            meta={"camera": im.get("camera")},
        ))
    return samples
