"""Drawing one frame and deriving its exact labels from the drawn pixels.

In: a Frame (World, Camera, robots as Humanoids, a Ball or None, motion blur as (length px,
angle rad) or None) and a numpy Generator (only the sensor noise draws from it). Out: a
Rendered: image (H, W, 3) uint8 BGR, seg (H, W) uint8 (0 background, 1 field, 2 lines), boxes
(N, 4) float32 xyxy pixels of the *visible* projection of each ball / goal post / robot with
their classes, keypoints (R, 6, 3) float32 (x, y, v) of the robots that got a box, in box order,
and each such robot's truncation (the share of its projected extent beyond the image border).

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

import math
from dataclasses import dataclass, field
from functools import lru_cache

import cv2
import numpy as np

from unified_net.synth.camera import NEAR, Camera
from unified_net.synth.field import SynthError
from unified_net.synth.ground import ground_and_walls
from unified_net.synth.objects import BALL_PATCHES, KEYPOINT_VISIBLE_PARTS, Ball, Humanoid, Solid, box_solids, goal_geometry, humanoids_geometry
from unified_net.synth.sensor import finish
from unified_net.synth.world import World

MIN_VISIBLE_PIXELS = 6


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
    # per keypoint row: 1 - (area of the robot's projected bounding box inside the image) / (its
    # whole area), KITTI's truncation; 1.0 where part of the robot lies behind the camera
    robot_truncation: list[float] = field(default_factory=list)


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
    patch = (n_ball @ BALL_PATCHES.T).max(axis=-1) > 0.93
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
    net = goal_geometry(league)[2]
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
    only draws the sensor noise. Stages: ground and walls, the humanoids' solids, their
    shadows, every solid projected at once, painting far to near (image and id buffer), the
    labels read from the id buffer, the sensor (blur, vignetting, noise)."""
    if len(frame.robots) > MAX_ROBOTS:
        raise SynthError(f"at most {MAX_ROBOTS} robots per frame, got {len(frame.robots)}")
    world, cam = frame.world, frame.camera
    image, seg = ground_and_walls(world, cam)
    bodies = _body_solids(frame.robots, world.people)
    posts, goal_frame, _ = world.goals
    _shadows(image, seg, cam, world, bodies.solids[:12 * len(frame.robots)] + posts, frame.ball)
    groups = _draw_groups(bodies, posts, world.clutter, goal_frame)
    proj = _project_solids(groups.solids, cam, world)
    idbuf, rank = _paint(image, cam, world, frame.ball, groups, proj, _far_to_near(frame, groups, proj))
    # Lines hidden by a standing object become field; people and clutter stand off the carpet.
    cv2.min(seg, cv2.LUT(idbuf, _LINE_CAP), dst=seg)

    boxes, classes = [], []
    if frame.ball is not None:
        box = _ball_box(frame.ball, cam, world.spec.ball_diameter / 2, idbuf)
        if box:
            boxes.append(box)
            classes.append("ball")
    post_boxes = _post_boxes(posts, groups, proj, idbuf)
    robot_boxes, keypoints, robot_index, truncation = _robot_labels(cam, bodies.keypoints, groups, proj, idbuf, rank)
    boxes += post_boxes + robot_boxes
    classes += ["goalpost"] * len(post_boxes) + ["robot"] * len(robot_boxes)

    image = finish(image, world, frame.blur, rng)
    return Rendered(
        image=image, seg=seg,
        boxes=np.asarray(boxes, np.float32).reshape(-1, 4), box_classes=classes,
        keypoints=np.asarray(keypoints, np.float32).reshape(-1, 6, 3), robot_index=robot_index, robot_truncation=truncation,
    )


@dataclass
class _Bodies:
    """The humanoids of a frame as solids: 12 boxes each (PARTS order), robots first with ids
    10 + 12 r + part, then people (id 1). robots / people: the same solids per humanoid;
    keypoints (N, 6, 3) world metres of all humanoids (None without any)."""

    solids: list[Solid]
    robots: list[list[Solid]]
    people: list[list[Solid]]
    keypoints: np.ndarray | None


def _body_solids(robots: list[Humanoid], people: list[Humanoid]) -> _Bodies:
    """Robots and people -> their solids and keypoints (see _Bodies)."""
    bodies = list(robots) + list(people)
    body_solids: list[Solid] = []
    keypoints_world = None
    if bodies:
        centres, axes, halfs, keypoints_world = humanoids_geometry(bodies)
        pids = [10 + 12 * i + p for i in range(len(robots)) for p in range(12)] + [1] * (12 * len(people))
        colours = np.concatenate([b.look.colours for b in bodies])
        body_solids = box_solids(centres.reshape(-1, 3), axes.reshape(-1, 3, 3), halfs.reshape(-1, 3), colours, pids)
    robot_solids = [body_solids[12 * i:12 * i + 12] for i in range(len(robots))]
    people_solids = [body_solids[12 * i:12 * i + 12] for i in range(len(robots), len(bodies))]
    return _Bodies(body_solids, robot_solids, people_solids, keypoints_world)


@dataclass
class _Groups:
    """The frame's solids in draw groups, one per object (a robot, a post, a person, a clutter
    box, the goal frames), robots first, then the posts: solids and their ids flat, solids
    first[g]:first[g + 1] form group g."""

    solids: list[Solid]
    ids: list[int]
    first: np.ndarray  # (G + 1,) int
    n_robots: int


def _draw_groups(bodies: _Bodies, posts: list[Solid], clutter: list[Solid], goal_frame: list[Solid]) -> _Groups:
    """Draw groups (see _Groups). Robots, posts, the ball keep their label ids; every other
    object gets its own id from 130 on, so that occlusion tests can tell objects apart."""
    groups: list[tuple[list[Solid], list[int]]] = [(g, [s.pid for s in g]) for g in bodies.robots]
    groups += [([p], [p.pid]) for p in posts]
    others = bodies.people + [[c] for c in clutter] + [goal_frame]
    groups += [(g, [min(255, 130 + k)] * len(g)) for k, g in enumerate(others)]
    all_solids = [s for g, _ in groups for s in g]
    ids = [pid for _, g_ids in groups for pid in g_ids]
    first = np.cumsum([0] + [len(g) for g, _ in groups])  # solid indices of each group
    return _Groups(all_solids, ids, first, len(bodies.robots))


def _far_to_near(frame: Frame, groups: _Groups, proj: _Projected) -> list[tuple[float, str, object]]:
    """What to draw, far to near by distance from the camera: (distance m, kind, payload) with
    kind "solids" (payload: the group's solid indices), "ball" or "net" (its pieces)."""
    world, vstart = frame.world, proj.vstart
    origin = np.asarray(frame.camera.position)
    objects = []
    first = groups.first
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
    return objects


def _paint(image: np.ndarray, cam: Camera, world: World, ball: Ball | None, groups: _Groups, proj: _Projected,
           objects: list[tuple[float, str, object]]) -> tuple[np.ndarray, list[int]]:
    """Painter's algorithm over `objects` (far first, see _far_to_near), far parts of a group
    first: draws into image (H, W, 3) float32 in place -> (idbuf (H, W) uint8: the id of the
    solid or ball shown at each pixel, 0 none; rank: drawing order per id, to tell nearer
    occluders)."""
    idbuf = np.zeros((cam.height, cam.width), np.uint8)
    rank = [0] * 256
    ids = groups.ids
    depth_mean, drawable, facing, colours, polys, pts, vstart, fstart = proj.depth_mean, proj.drawable, proj.facing, proj.colours, proj.polys, proj.pts, proj.vstart, proj.fstart
    for order_i, (_, kind, payload) in enumerate(objects):
        if kind == "ball":
            rank[2] = order_i
            _draw_ball(image, idbuf, cam, world, ball, 2)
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
    return idbuf, rank


def _box_around(idbuf: np.ndarray, lo: int, hi: int, points_uv: np.ndarray, pad: float) -> list[float] | None:
    """The visible box of ids lo..hi near the points uv (N, 2) (window padded by pad pixels)."""
    h, w = idbuf.shape
    region = _region(points_uv, pad, w, h)
    return None if region is None else _visible_box(idbuf, lo, hi, region)


def _ball_box(ball: Ball, cam: Camera, radius: float, idbuf: np.ndarray) -> list[float] | None:
    buv, _ = cam.project(ball.position[None] + radius * np.concatenate([np.eye(3), -np.eye(3)]) * 1.5)
    return _box_around(idbuf, 2, 2, buv, 3)


def _post_boxes(posts: list[Solid], groups: _Groups, proj: _Projected, idbuf: np.ndarray) -> list[list[float]]:
    """xyxy boxes of the visible goal posts, in post order."""
    boxes = []
    for j, post in enumerate(posts):
        k = groups.first[groups.n_robots + j]
        if proj.depth_min[k] <= NEAR:
            continue
        box = _box_around(idbuf, post.pid, post.pid, proj.uv[proj.vstart[k]:proj.vstart[k + 1]], 2)
        if box:
            boxes.append(box)
    return boxes


def _robot_labels(cam: Camera, keypoints_world: np.ndarray | None, groups: _Groups, proj: _Projected, idbuf: np.ndarray,
                  rank: list[int]) -> tuple[list[list[float]], list[np.ndarray], list[int], list[float]]:
    """(xyxy boxes, keypoints (6, 3) each, index into Frame.robots, truncation) of the robots that are visible."""
    boxes, keypoints, robot_index, truncation = [], [], [], []
    h, w = idbuf.shape
    first, vstart = groups.first, proj.vstart
    if groups.n_robots:  # every robot's keypoints in one projection, as lists for the loop below
        kuv_all, kz_all = cam.project(keypoints_world[:groups.n_robots].reshape(-1, 3))
        kuv_all, kz_all = kuv_all.reshape(-1, 6, 2).tolist(), kz_all.reshape(-1, 6).tolist()
    for i in range(groups.n_robots):
        lo, hi = 10 + 12 * i, 10 + 12 * i + 11
        uv = proj.uv[vstart[first[i]]:vstart[first[i + 1]]]
        box = _box_around(idbuf, lo, hi, uv, 2)
        if not box:
            continue
        boxes.append(box)
        robot_index.append(i)
        keypoints.append(_robot_keypoints(idbuf, rank, lo, hi, kuv_all[i], kz_all[i]))
        truncation.append(_truncation(uv, w, h))
    return boxes, keypoints, robot_index, truncation


def _truncation(uv: np.ndarray, w: int, h: int) -> float:
    """Projected vertices uv (N, 2) pixels (nan behind the camera) -> the share of their bounding
    box outside the w x h image (1.0 when some lie behind the camera)."""
    if not np.isfinite(uv).all():
        return 1.0
    (x0, y0), (x1, y1) = uv.min(axis=0), uv.max(axis=0)
    area = max(x1 - x0, 1e-6) * max(y1 - y0, 1e-6)
    inside = max(0.0, min(x1, w) - max(x0, 0.0)) * max(0.0, min(y1, h) - max(y0, 0.0))
    return float(min(1.0, max(0.0, 1.0 - inside / area)))


def _robot_keypoints(idbuf: np.ndarray, rank: list[int], lo: int, hi: int, kuv: list[list[float]], kz: list[float]) -> np.ndarray:
    """One robot's keypoints (6, 3) float32 (x, y, v) from their pixels kuv (6, 2) and depths kz
    (6,): what the id buffer shows there decides v (see the module docstring)."""
    h, w = idbuf.shape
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
    return kps
