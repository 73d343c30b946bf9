"""Bottom-up multi-robot pose grouping (reference-design section 3), numpy only.

In: one image's raw pose maps, `s4` (L + K + 1, h, w) at stride 4 and optionally `s2`
(K + 1, 2h, 2w) at stride 2 (layout in the network output contract; K keypoints, L one limb
heatmap per limb of the skeleton or two PAF channels, x then y), and the task's vocabulary
(the skeleton and K, from its HeadMeta: 6 keypoints and 5 limbs for the shipped model).
Out: a list of `GroupedRobot` (keypoints (K, 3) x, y, score in network-input pixels, score 0 =
missing; robot score), best first. The parser maps them to original-image pixels.

Steps: the keypoint maps are fused on the stride-2 grid (the s4 map resized bilinearly onto it
and averaged with s2; with fuse_s2 False, or without s2, the s4 maps alone on their grid); NMS
(peak_nms_kernel cells square: a weak, broad blob has several maxima, and each would start a
jumbled skeleton of the same robot), threshold, top-k candidates
per keypoint type with sub-cell refinement; every
candidate pair of a limb gets a line-integral score (heatmap value, or for PAF the dot product
of the field with the unit vector src -> dst, OpenPose style: the mean over the line, or with
limb_quantile a low quantile of the samples) with the long-limb penalty and the 80 % rule,
sampling the stride-4 limb maps bilinearly at input coordinates; greedy one-to-one matching
per limb; assembly over the trunk-rooted star. The paper resizes every map to the input size first; sampling the same bilinear surfaces where they are needed gives
the same values at a small fraction of the cost (the parser's CPU budget is a few ms).

Deliberate differences from the reference code (both are bugs there):
- sub-threshold peaks are dropped, never kept as candidates at (0, 0);
- assembly never overwrites a keypoint a robot already has: a connection that would is skipped.
Scores: a keypoint attached by a limb gets that limb's connection score; the root (trunk),
which no limb attaches, gets its own heatmap peak value. Both are clipped to [0, 1].
Robot score = mean over the K keypoint scores, missing = 0.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Protocol

import cv2
import numpy as np

from heads.common import limb_channels
from heads.decoding import cell_to_input, find_peaks_per_map, finite_or, input_to_cell, resize_maps
from heads.meta import OUTPUT_STRIDE

MAX_LINE_SAMPLES = 20

class GroupingSettings(Protocol):
    """What grouping reads of the robot_pose task's options (tasks.robot_pose.RobotPoseOptions
    holds the values and defaults; this only names the fields, so heads/ need not import tasks/)."""

    limb_encoding: str
    multi_scale: bool
    peak_threshold: float
    top_k: int
    max_robots: int
    limb_min_share: float
    limb_min_value: float
    peak_nms_kernel: int
    fuse_s2: bool
    limb_quantile: float | None


@dataclass(frozen=True)
class GroupedRobot:
    """keypoints: (K, 3) float32 x, y, score in network-input pixels (score 0 = missing)."""

    keypoints: np.ndarray
    score: float


@dataclass(frozen=True)
class Connection:
    """An accepted limb candidate pair: indices into the src/dst candidate lists."""

    src: int
    dst: int
    conn: float  # line-integral score incl. the long-limb penalty
    match: float  # 0.5 conn + 0.25 peak(src) + 0.25 peak(dst): the greedy order


def fuse_maps(s4: np.ndarray, s2: np.ndarray | None, opts: GroupingSettings, num_keypoints: int, num_limbs: int) -> tuple[np.ndarray, int, np.ndarray]:
    """Raw maps of one image -> (keypoints (K, h', w') fused on the finest grid, its stride,
    limbs (L, h, w) at stride 4 as they are)."""
    nl = limb_channels(opts.limb_encoding, num_limbs)
    expected = nl + num_keypoints + 1
    if s4.ndim != 3 or s4.shape[0] != expected:
        raise ValueError(f"robot_pose.s4 must have shape ({expected}, h, w) for limb_encoding {opts.limb_encoding!r}, got {s4.shape}")
    s4 = finite_or(s4, 0.0)
    limbs = s4[:nl]
    keypoints = s4[nl : nl + num_keypoints]
    if s2 is None:
        return keypoints, 4, limbs
    grid_hw = (s4.shape[1] * 2, s4.shape[2] * 2)
    if s2.ndim != 3 or s2.shape[0] != num_keypoints + 1 or tuple(s2.shape[1:]) != grid_hw:
        raise ValueError(f"robot_pose.s2 must have shape ({num_keypoints + 1}, {grid_hw[0]}, {grid_hw[1]}), got {s2.shape}")
    # resize_maps samples at the centres of a stride-1 grid; the stride-2 grid is that grid of
    # the s4 maps seen at half their stride. Halving before the sum (exact in binary) takes
    # one pass over the large maps less and cannot overflow.
    fused = resize_maps(keypoints * np.float32(0.5), 2, grid_hw)
    fine = finite_or(s2[:num_keypoints], 0.0)
    for k in range(num_keypoints):
        cv2.scaleAdd(fine[k], 0.5, fused[k], dst=fused[k])
    return fused, 2, limbs


def keypoint_candidates(keypoints: np.ndarray, stride: int, opts: GroupingSettings) -> list[np.ndarray]:
    """(K, h, w) fused maps on a grid of `stride` -> per keypoint type an (n, 3) array x, y
    (input coordinates), peak value (n <= top_k)."""
    out = find_peaks_per_map(keypoints, opts.peak_threshold, top_k=opts.top_k, kernel=opts.peak_nms_kernel)
    for peaks in out:
        peaks[:, :2] = cell_to_input(peaks[:, :2], stride)
    return out


def _sample(maps: np.ndarray, channels: np.ndarray, xs: np.ndarray, ys: np.ndarray, stride: int = OUTPUT_STRIDE) -> np.ndarray:
    """(C, h, w) maps of `stride`, channel `channels` (broadcast against xs) sampled
    bilinearly at continuous input points (border replicated) -> xs.shape."""
    h, w = maps.shape[1:]
    u = np.clip(input_to_cell(xs, stride), 0, w - 1)
    v = np.clip(input_to_cell(ys, stride), 0, h - 1)
    u0, v0 = np.floor(u).astype(np.int64), np.floor(v).astype(np.int64)
    u1, v1 = np.minimum(u0 + 1, w - 1), np.minimum(v0 + 1, h - 1)
    fu, fv = u - u0, v - v0
    top = maps[channels, v0, u0] * (1 - fu) + maps[channels, v0, u1] * fu
    bottom = maps[channels, v1, u0] * (1 - fu) + maps[channels, v1, u1] * fu
    return top * (1 - fv) + bottom * fv


def score_limbs(limb_maps: np.ndarray, candidates: list[np.ndarray], opts: GroupingSettings, skeleton: tuple[tuple[int, int], ...]) -> list[list[Connection]]:
    """Per limb of `skeleton`, the line-integral scores of all (src, dst) candidate pairs,
    greedily matched one-to-one by match score. limb_maps: (L, h, w) heatmaps or (2L, h, w)
    PAF (x, y per limb) at stride 4; candidates: per keypoint type (n, 3) x, y, peak value.
    All limbs are sampled in one vectorised pass (candidate lists padded to the longest)."""
    paf = opts.limb_encoding == "paf"
    srcs = [candidates[s] for s, _ in skeleton]
    dsts = [candidates[d] for _, d in skeleton]
    na, nb = max((len(c) for c in srcs), default=0), max((len(c) for c in dsts), default=0)
    if na == 0 or nb == 0:
        return [[] for _ in skeleton]
    num = len(skeleton)
    src = np.zeros((num, na, 3), np.float32)
    dst = np.zeros((num, nb, 3), np.float32)
    for li in range(num):
        src[li, : len(srcs[li])] = srcs[li]
        dst[li, : len(dsts[li])] = dsts[li]
    img_h = limb_maps.shape[1] * OUTPUT_STRIDE  # the input height, for the long-limb penalty
    a = src[:, :, None, :2]  # (L, na, 1, 2)
    b = dst[:, None, :, :2]  # (L, 1, nb, 2)
    vec = b - a
    dist = np.hypot(vec[..., 0], vec[..., 1])  # (L, na, nb)
    n = np.minimum(np.rint(dist + 1), MAX_LINE_SAMPLES).astype(np.int64)
    # Sample MAX_LINE_SAMPLES points per pair and mask the ones beyond each pair's own n, so
    # that all pairs of all limbs are scored in one pass.
    steps = np.arange(MAX_LINE_SAMPLES)
    t = steps / np.maximum(n - 1, 1)[..., None]  # (L, na, nb, S)
    in_use = steps < n[..., None]
    t = np.minimum(t, 1.0)
    px = a[..., 0, None] + t * vec[..., 0, None]
    py = a[..., 1, None] + t * vec[..., 1, None]
    limb = np.arange(num).reshape(num, 1, 1, 1)
    if paf:
        safe = np.maximum(dist, 1e-6)
        fx, fy = _sample(limb_maps, 2 * limb, px, py), _sample(limb_maps, 2 * limb + 1, px, py)
        values = fx * (vec[..., 0] / safe)[..., None] + fy * (vec[..., 1] / safe)[..., None]
    else:
        values = _sample(limb_maps, limb, px, py)
    values = np.where(in_use, values, 0.0)
    if opts.limb_quantile is None:  # the paper: the mean over the line
        line = values.sum(-1) / n
    else:  # a low quantile: a line that leaves the limb map for a stretch (into a neighbour) scores low
        ordered = np.sort(np.where(in_use, values, np.inf), axis=-1)
        k = np.floor(opts.limb_quantile * (n - 1)).astype(np.int64)
        line = np.take_along_axis(ordered, k[..., None], -1)[..., 0]
    with np.errstate(divide="ignore"):
        penalty = np.minimum(0.5 * img_h / np.maximum(dist, 1e-6) - 1.0, 0.0)
    conn = line + penalty
    share = ((values > opts.limb_min_value) & in_use).sum(-1) / n
    ok = (share >= opts.limb_min_share) & (conn > 0)
    match = 0.5 * conn + 0.25 * src[:, :, None, 2] + 0.25 * dst[:, None, :, 2]
    out: list[list[Connection]] = []
    for li in range(num):
        ka, kb = len(srcs[li]), len(dsts[li])
        ok_l, match_l, conn_l = ok[li, :ka, :kb], match[li, :ka, :kb], conn[li, :ka, :kb]
        pairs = np.argwhere(ok_l)
        order = np.argsort(-match_l[ok_l], kind="stable")
        used_src: set[int] = set()
        used_dst: set[int] = set()
        accepted: list[Connection] = []
        for i, j in pairs[order].tolist():
            if i in used_src or j in used_dst:
                continue
            used_src.add(i)
            used_dst.add(j)
            accepted.append(Connection(i, j, float(conn_l[i, j]), float(match_l[i, j])))
        out.append(accepted)
    return out


def score_limb(limb: np.ndarray, src: np.ndarray, dst: np.ndarray, opts: GroupingSettings) -> list[Connection]:
    """One limb: limb (1, h, w) heatmap or (2, h, w) PAF (x, y) at stride 4, candidates
    src (na, 3) and dst (nb, 3) -> its accepted connections (see score_limbs)."""
    return score_limbs(limb, [np.asarray(src, np.float32), np.asarray(dst, np.float32)], opts, skeleton=((0, 1),))[0]


def _root_keypoints(skeleton: tuple[tuple[int, int], ...]) -> set[int]:
    """Keypoint types that no limb attaches (the trunk for the star skeleton)."""
    return {s for s, _ in skeleton} - {d for _, d in skeleton}


def assemble(
    candidates: list[np.ndarray],
    connections: list[list[Connection]],
    skeleton: tuple[tuple[int, int], ...],
) -> list[tuple[np.ndarray, np.ndarray]]:
    """Per-limb accepted connections -> robots as (candidate index per keypoint type (K,) int,
    -1 = missing; keypoint scores (K,) float32). OpenPose-style: extend the robot that owns an
    endpoint, merge two robots that share no keypoint type, else start a new robot; a
    connection that would replace a keypoint a robot already has is skipped."""
    num_types = len(candidates)
    roots = _root_keypoints(skeleton)
    robots: list[tuple[np.ndarray, np.ndarray]] = []

    def score_of(kind: int, cand: int, conn: float) -> float:
        raw = candidates[kind][cand, 2] if kind in roots else conn
        return float(np.clip(raw, 0.0, 1.0))

    def owner(kind: int, cand: int) -> int | None:
        for r, (idx, _) in enumerate(robots):
            if idx[kind] == cand:
                return r
        return None

    for (s, d), limb_conns in zip(skeleton, connections):
        for c in limb_conns:
            ra, rb = owner(s, c.src), owner(d, c.dst)
            if ra is None and rb is None:
                idx = np.full(num_types, -1, dtype=np.int64)
                scores = np.zeros(num_types, dtype=np.float32)
                idx[s], idx[d] = c.src, c.dst
                scores[s], scores[d] = score_of(s, c.src, c.conn), score_of(d, c.dst, c.conn)
                robots.append((idx, scores))
            elif rb is None:
                idx, scores = robots[ra]
                if idx[d] == -1:
                    idx[d], scores[d] = c.dst, score_of(d, c.dst, c.conn)
            elif ra is None:
                idx, scores = robots[rb]
                if idx[s] == -1:
                    idx[s], scores[s] = c.src, score_of(s, c.src, c.conn)
            elif ra != rb:
                (ia, sa), (ib, sb) = robots[ra], robots[rb]
                if not np.any((ia >= 0) & (ib >= 0)):
                    robots[ra] = (np.where(ia >= 0, ia, ib), np.where(ia >= 0, sa, sb))
                    del robots[rb]
    return robots


def group_robots(s4: np.ndarray, s2: np.ndarray | None, opts: GroupingSettings, skeleton: tuple[tuple[int, int], ...], num_keypoints: int) -> list[GroupedRobot]:
    """One image's raw pose maps -> robots in network-input pixels, best first (<= max_robots),
    for the vocabulary of `num_keypoints` keypoints joined by the (src, dst) limbs of `skeleton`."""
    keypoint_maps, stride, limb_maps = fuse_maps(s4, s2 if opts.multi_scale and opts.fuse_s2 else None, opts, num_keypoints, len(skeleton))
    candidates = keypoint_candidates(keypoint_maps, stride, opts)
    connections = score_limbs(limb_maps, candidates, opts, skeleton)
    robots = []
    for idx, scores in assemble(candidates, connections, skeleton):
        kps = np.zeros((num_keypoints, 3), dtype=np.float32)
        for k in np.nonzero(idx >= 0)[0]:
            kps[k, :2] = candidates[k][idx[k], :2]
            kps[k, 2] = scores[k]
        robots.append(GroupedRobot(kps, float(scores.sum() / num_keypoints)))
    robots.sort(key=lambda r: -r.score)
    return robots[: opts.max_robots]
