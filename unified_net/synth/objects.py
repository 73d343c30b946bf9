"""Objects as convex solids: boxes, octagonal prisms, humanoids (robots and people), ball, goals.

In: sizes and positions in world metres, angles in radians, colours BGR 0-255, a numpy
Generator for random looks, poses and ball patterns. Out: Solids (verts (V, 3) world metres,
faces (F, 4) vertex indices, outward normals (F, 3), colour, id-buffer id); per humanoid 12
part boxes and 6 keypoints (6, 3) world metres in vocab.KEYPOINT_NAMES order; the goals' posts,
frames and net segments (S, 2, 3) world metres; a Ball (centre (3,), orientation (3, 3)).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from functools import cached_property, lru_cache
from typing import TYPE_CHECKING

import numpy as np

from unified_net.core.field import FieldSpec
from unified_net.synth.field import league_spec

if TYPE_CHECKING:
    from unified_net.synth.world import World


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


def rot_z(a: float) -> np.ndarray:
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

    rot = np.array([rot_z(h.yaw) @ _FALL_ROTATIONS[h.pose.fall] if h.pose.fall else rot_z(h.yaw) for h in hs], float).reshape(n, 3, 3)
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


# ----------------------------------------------------------------------------- ball


@dataclass
class Ball:
    position: np.ndarray  # centre (3,)
    orientation: np.ndarray  # (3, 3) ball frame -> world
    base: np.ndarray  # BGR
    patch: np.ndarray


# The ball's 12 patch centres (icosahedron vertices), unit vectors in the ball frame.
BALL_PATCHES = _unit(np.array([[0, 1, p] for p in (-1.618, 1.618)] + [[0, -1, p] for p in (-1.618, 1.618)]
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


def sample_ball(rng: np.random.Generator, position: np.ndarray) -> Ball:
    base = np.full(3, rng.uniform(215, 250))
    patch = np.full(3, rng.uniform(10, 50)) if rng.random() < 0.8 else rng.uniform(20, 200, 3)
    return Ball(np.asarray(position, float), random_rotation(rng), base, patch)


# ----------------------------------------------------------------------------- goals


@lru_cache(maxsize=4)
def goal_geometry(league: str) -> tuple[tuple[Solid, ...], tuple[Solid, ...], np.ndarray]:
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
    posts, frame, net = goal_geometry(world.spec.name)

    def paint(solids: tuple[Solid, ...]) -> list[Solid]:
        return [Solid(s.verts, s.faces, s.normals, world.goal_colour, s.pid) for s in solids]

    return paint(posts), paint(frame), net
