"""Test helper: raw network output maps rendered from known labels (no network involved).

In: robots (R, 6, 3) x, y, v in network-input pixels, blobs, label maps. Out: the dicts of
(1, C, h, w) float32 arrays named as in the network output contract, so that decoders can be
checked against answers known in advance.
"""

from __future__ import annotations

import numpy as np

from heads.decoding import cell_to_input, input_to_cell
from unified_net.core.registry import task_class
from unified_net.core.sample import Sample
from unified_net.core.vocab import SKELETON


def _grid(input_hw: tuple[int, int], stride: int) -> tuple[np.ndarray, np.ndarray]:
    h, w = input_hw[0] // stride, input_hw[1] // stride
    ys, xs = np.mgrid[0:h, 0:w].astype(np.float32)
    return xs, ys


def gaussian_map(points: np.ndarray, input_hw: tuple[int, int], stride: int, sigma_cells: float) -> np.ndarray:
    """(N, 2) input-pixel points -> (h, w) max of Gaussians with sigma in output cells."""
    xs, ys = _grid(input_hw, stride)
    out = np.zeros_like(xs)
    for cx, cy in input_to_cell(np.asarray(points, dtype=np.float32).reshape(-1, 2), stride):
        out = np.maximum(out, np.exp(-((xs - cx) ** 2 + (ys - cy) ** 2) / (2 * sigma_cells**2)))
    return out


def _segment_distance(px: np.ndarray, py: np.ndarray, a: np.ndarray, b: np.ndarray) -> np.ndarray:
    ab = b - a
    t = np.clip(((px - a[0]) * ab[0] + (py - a[1]) * ab[1]) / max(float(ab @ ab), 1e-6), 0, 1)
    return np.hypot(px - (a[0] + t * ab[0]), py - (a[1] + t * ab[1]))


def pose_outputs(robots: np.ndarray, input_hw: tuple[int, int], encoding: str = "heatmap", multi_scale: bool = True, limb_sigma: float = 8.0) -> dict[str, np.ndarray]:
    """Render robot_pose.s4 (and .s2) for robots in input pixels (v > 0 = present)."""
    robots = np.asarray(robots, dtype=np.float32).reshape(-1, 6, 3)
    xs, ys = _grid(input_hw, 4)
    px, py = cell_to_input(xs, 4), cell_to_input(ys, 4)
    limb_maps = []
    for s, d in SKELETON:
        heat = np.zeros_like(xs)
        paf = np.zeros((2,) + xs.shape, dtype=np.float32)
        count = np.zeros_like(xs)
        for r in robots:
            if r[s, 2] <= 0 or r[d, 2] <= 0:
                continue
            dist = _segment_distance(px, py, r[s, :2], r[d, :2])
            heat = np.maximum(heat, np.exp(-(dist**2) / (2 * limb_sigma**2)))
            band = dist <= limb_sigma
            unit = (r[d, :2] - r[s, :2]) / max(float(np.linalg.norm(r[d, :2] - r[s, :2])), 1e-6)
            paf[:, band] += unit[:, None]
            count += band
        if encoding == "paf":
            limb_maps.extend(paf / np.maximum(count, 1))
        else:
            limb_maps.append(heat)

    def keypoint_stack(stride: int) -> np.ndarray:
        maps = [gaussian_map(robots[robots[:, k, 2] > 0, k, :2], input_hw, stride, 2.0) for k in range(6)]
        return np.stack(maps + [1.0 - np.max(maps, axis=0)])

    out = {"robot_pose.s4": np.concatenate([np.stack(limb_maps), keypoint_stack(4)])[None].astype(np.float32)}
    if multi_scale:
        out["robot_pose.s2"] = keypoint_stack(2)[None].astype(np.float32)
    return out


def robot(trunk_xy: tuple[float, float], scale: float = 1.0) -> np.ndarray:
    """A standing robot (6, 3) around its trunk: head above, hands beside, feet below."""
    offsets = np.array([[0, -40], [0, 0], [-25, 10], [25, 10], [-10, 60], [10, 60]], dtype=np.float32) * scale
    kps = np.ones((6, 3), dtype=np.float32)
    kps[:, :2] = np.asarray(trunk_xy, dtype=np.float32) + offsets
    return kps


def codec_outputs(samples: list[Sample], hw: tuple[int, int], options: dict[str, dict]) -> dict[str, np.ndarray]:
    """Samples drawn on the (H, W) network canvas -> the raw outputs of a perfect network,
    made by the real task codecs (segmentation: logits 10 for the label of each cell centre)."""
    tasks = {name: task_class(name)(name, options[name]) for name in options}
    per = [{name: t.encode(s, hw) for name, t in tasks.items()} for s in samples]
    rows = cell_to_input(np.arange(hw[0] // 4), 4).round().astype(int)
    cols = cell_to_input(np.arange(hw[1] // 4), 4).round().astype(int)
    out = {}
    if "robot_pose" in tasks:
        out["robot_pose.s4"] = np.stack([np.concatenate([p["robot_pose"]["limbs"], p["robot_pose"]["keypoints_s4"]]) for p in per])
        if "keypoints_s2" in per[0]["robot_pose"]:
            out["robot_pose.s2"] = np.stack([p["robot_pose"]["keypoints_s2"] for p in per])
    if "ball_goal" in tasks:
        out["ball_goal.heatmap"] = np.stack([p["ball_goal"]["heatmap"] for p in per])
        out["ball_goal.size"] = np.stack([p["ball_goal"]["size"] for p in per])
    if "field_lines" in tasks:
        k = len(options["field_lines"].get("classes", (0, 1, 2)))
        # Ignored (255) cells get all-zero logits: no class wins, the parser picks background.
        eye = np.concatenate([np.eye(k, dtype=np.float32), np.zeros((256 - k, k), np.float32)])
        out["field_lines.logits"] = np.stack([10.0 * eye[p["field_lines"]["labels"][np.ix_(rows, cols)]].transpose(2, 0, 1) for p in per])
    return {key: v.astype(np.float32) for key, v in out.items()}
