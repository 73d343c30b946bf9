"""Pure-numpy decoding helpers shared by the parser and pose grouping.

- `find_peaks`: one (H, W) float map -> (N, 3) float32 rows (x, y, score) in map pixels,
  local maxima by k x k max-pool NMS, threshold, sub-pixel refinement, distance
  suppression and top-k. Non-finite values (NaN, inf) never become peaks; a flat map
  has no peaks.
- `cell_to_input` / `input_to_cell`: the convention tying output-map cells to network-input
  coordinates, the same as heads.common: coordinates are continuous, pixel j covers [j, j + 1),
  and cell u of a stride-s map covers [u s, (u + 1) s), centred on (u + 0.5) s (what bilinear
  resizing with align_corners=False assumes).
- `sample_maps` / `resize_maps`: (C, h, w) maps of stride s -> (C, H, W) maps sampled
  bilinearly at given input coordinates / at the centre of every input pixel.
- `field_boundary`: (H, W) label map -> (N, 2) float32 polyline (x, y) of the topmost field
  pixel per sampled column.
"""

from __future__ import annotations

import cv2
import numpy as np


def cell_to_input(xy: np.ndarray, stride: float) -> np.ndarray:
    """Map-cell coordinates (any shape, x and y alike) -> network-input pixel coordinates."""
    return (np.asarray(xy, dtype=np.float32) + 0.5) * stride


def input_to_cell(xy: np.ndarray, stride: float) -> np.ndarray:
    """Network-input pixel coordinates (any shape, x and y alike) -> map-cell coordinates."""
    return np.asarray(xy, dtype=np.float32) / stride - 0.5


def finite_or(maps: np.ndarray, fill: float) -> np.ndarray:
    """float32 copy with NaN/inf replaced by `fill` (regressed maps can blow up; the
    decoders must survive that, not propagate it)."""
    maps = np.asarray(maps, dtype=np.float32)
    return np.where(np.isfinite(maps), maps, np.float32(fill))


def sample_maps(maps: np.ndarray, stride: float, xs: np.ndarray, ys: np.ndarray) -> np.ndarray:
    """(C, h, w) maps of the given stride, sampled bilinearly at the network-input
    x coordinates xs (W,) and y coordinates ys (H,) -> (C, H, W) float32 (border replicated)."""
    maps = np.asarray(maps, dtype=np.float32)
    shape = (len(ys), len(xs))
    map_x = np.ascontiguousarray(np.broadcast_to(input_to_cell(xs, stride)[None, :], shape), dtype=np.float32)
    map_y = np.ascontiguousarray(np.broadcast_to(input_to_cell(ys, stride)[:, None], shape), dtype=np.float32)
    out = np.empty((maps.shape[0],) + shape, dtype=np.float32)
    # cv2.remap takes up to 4 interleaved channels per call: one pass per 4 maps.
    for c in range(0, maps.shape[0], 4):
        group = np.ascontiguousarray(maps[c : c + 4].transpose(1, 2, 0))
        warped = cv2.remap(group, map_x, map_y, interpolation=cv2.INTER_LINEAR, borderMode=cv2.BORDER_REPLICATE)
        out[c : c + 4] = warped.reshape(shape + (-1,)).transpose(2, 0, 1)
    return out


def argmax_channels(maps: np.ndarray) -> np.ndarray:
    """(C, H, W) -> (H, W) uint8 index of the largest channel, ties to the lowest index
    (a plane-by-plane compare: several times faster than np.argmax over axis 0)."""
    best = maps[0].copy()
    labels = np.zeros(best.shape, dtype=np.uint8)
    for c in range(1, maps.shape[0]):
        better = maps[c] > best
        labels[better] = c
        np.maximum(best, maps[c], out=best)
    return labels


def resize_maps(maps: np.ndarray, stride: float, out_hw: tuple[int, int]) -> np.ndarray:
    """(C, h, w) float maps of the given stride -> (C, H, W) float32 sampled at the centre of
    every input pixel: index j of the result stands for coordinate j + 0.5."""
    return sample_maps(maps, stride, np.arange(out_hw[1], dtype=np.float32) + 0.5, np.arange(out_hw[0], dtype=np.float32) + 0.5)


def _local_maxima(values: np.ndarray, kernel: int) -> np.ndarray:
    """Bool mask of pixels that are the maximum of their k x k window. On a plateau only the
    first pixel in raster order survives (ties with earlier neighbours lose), and a pixel
    whose window is completely flat is no peak at all (constant maps give nothing)."""
    r = kernel // 2
    h, w = values.shape
    low = np.pad(values, r, constant_values=-np.inf)
    nan = np.pad(values, r, constant_values=np.nan)  # padding must not count as "lower"
    is_max = np.ones((h, w), dtype=bool)
    any_lower = np.zeros((h, w), dtype=bool)
    for dy in range(-r, r + 1):
        for dx in range(-r, r + 1):
            if dy == 0 and dx == 0:
                continue
            neighbour = low[r + dy : r + dy + h, r + dx : r + dx + w]
            earlier = dy < 0 or (dy == 0 and dx < 0)
            is_max &= (values > neighbour) if earlier else (values >= neighbour)
            any_lower |= values > nan[r + dy : r + dy + h, r + dx : r + dx + w]
    return is_max & any_lower


def _parabola_offset(left: np.ndarray, centre: np.ndarray, right: np.ndarray) -> np.ndarray:
    """Sub-pixel offset of the vertex of the parabola through three samples, in [-0.5, 0.5].
    Fitted on log values when all three are positive: exact for Gaussian blobs."""
    positive = (left > 0) & (centre > 0) & (right > 0)
    with np.errstate(divide="ignore", invalid="ignore"):
        l_ = np.where(positive, np.log(np.where(positive, left, 1)), left)
        c_ = np.where(positive, np.log(np.where(positive, centre, 1)), centre)
        r_ = np.where(positive, np.log(np.where(positive, right, 1)), right)
        denom = l_ - 2 * c_ + r_
        offset = np.where(denom < 0, 0.5 * (l_ - r_) / np.where(denom < 0, denom, -1), 0.0)
    offset = np.where(np.isfinite(offset), offset, 0.0)
    return np.clip(offset, -0.5, 0.5)


def suppress_close(peaks: np.ndarray, min_distance: float) -> np.ndarray:
    """(N, 3) peaks sorted by score (descending) -> the subset where no kept peak lies
    closer than min_distance to a higher-scoring kept one (greedy)."""
    if min_distance <= 0 or len(peaks) < 2:
        return peaks
    keep: list[int] = []
    for i in range(len(peaks)):
        if all(np.hypot(*(peaks[i, :2] - peaks[j, :2])) >= min_distance for j in keep):
            keep.append(i)
    return peaks[keep]


def find_peaks(
    heatmap: np.ndarray,
    threshold: float,
    top_k: int | None = None,
    kernel: int = 3,
    min_distance: float = 0.0,
    refine: bool = True,
) -> np.ndarray:
    """(H, W) map -> (N, 3) float32 (x, y, score), best first; x, y in map pixels (sub-pixel
    when `refine`), score = the map value at the peak pixel. Only peaks with score > threshold;
    peaks closer than `min_distance` map pixels to a better one are dropped; at most top_k."""
    if kernel < 1 or kernel % 2 == 0:
        raise ValueError(f"NMS kernel must be a positive odd number, got {kernel}")
    heatmap = np.asarray(heatmap, dtype=np.float32)
    if heatmap.ndim != 2:
        raise ValueError(f"find_peaks expects an (H, W) map, got shape {heatmap.shape}")
    values = finite_or(heatmap, -np.inf)
    mask = _local_maxima(values, kernel) & (values > threshold)
    ys, xs = np.nonzero(mask)
    if len(xs) == 0:
        return np.zeros((0, 3), dtype=np.float32)
    scores = values[ys, xs]
    order = np.argsort(-scores, kind="stable")
    ys, xs, scores = ys[order], xs[order], scores[order]
    fx = xs.astype(np.float32)
    fy = ys.astype(np.float32)
    if refine:
        edge = np.pad(values, 1, mode="edge")
        edge = np.where(np.isfinite(edge), edge, 0.0)
        c = edge[ys + 1, xs + 1]
        fx += _parabola_offset(edge[ys + 1, xs], c, edge[ys + 1, xs + 2])
        fy += _parabola_offset(edge[ys, xs + 1], c, edge[ys + 2, xs + 1])
    peaks = np.stack([fx, fy, scores], axis=1).astype(np.float32)
    peaks = suppress_close(peaks, min_distance)
    if top_k is not None:
        peaks = peaks[:top_k]
    return peaks


def field_boundary(labels: np.ndarray, field_ids: tuple[int, ...] = (1, 2), step: int = 4) -> np.ndarray:
    """(H, W) integer label map -> (N, 2) float32 polyline (x, y) of pixel indices: for every
    `step`-th column the topmost pixel whose class is in field_ids (lines count as field: the far touch line is
    the field's top edge). Columns without any field pixel are left out."""
    if step < 1:
        raise ValueError(f"field boundary column step must be >= 1, got {step}")
    labels = np.asarray(labels)
    if labels.ndim != 2:
        raise ValueError(f"field_boundary expects an (H, W) label map, got shape {labels.shape}")
    columns = np.arange(0, labels.shape[1], step)
    is_field = np.isin(labels[:, columns], field_ids)
    has_field = is_field.any(axis=0)
    top = is_field.argmax(axis=0)
    return np.stack([columns[has_field], top[has_field]], axis=1).astype(np.float32)
