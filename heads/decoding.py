"""Pure-numpy decoding helpers shared by the parser and pose grouping.

- `find_peaks` / `find_peaks_per_map`: one (H, W) float map / (C, H, W) maps -> (N, 3)
  float32 rows (x, y, score) in map pixels (per map), local maxima by k x k max-pool NMS,
  threshold, sub-pixel refinement, distance suppression and top-k. Non-finite values (NaN,
  inf) never become peaks; a flat map has no peaks.
- `cell_to_input` / `input_to_cell`: output-map cells <-> network-input coordinates, by the grid
  convention stated in heads.common.
- `sample_grid` / `resize_maps`: (C, h, w) maps of stride s -> (C, H, W) maps sampled
  bilinearly on a regular grid of input coordinates / at the centre of every input pixel.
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
    """float32 maps with NaN/inf replaced by `fill` (regressed maps can blow up; the
    decoders must survive that, not propagate it). Maps that are all finite come back as
    they are, not copied: callers only read them."""
    maps = np.asarray(maps, dtype=np.float32)
    # NaN propagates through min and max, +-inf shows in one of them: two fast passes (a sum
    # in float64 would take four times as long).
    if maps.size == 0 or (np.isfinite(maps.min()) and np.isfinite(maps.max())):
        return maps
    return np.where(np.isfinite(maps), maps, np.float32(fill))


def sample_grid(maps: np.ndarray, stride: float, origin: tuple[float, float], step: tuple[float, float], out_hw: tuple[int, int]) -> np.ndarray:
    """(C, h, w) maps of the given stride, sampled bilinearly on the regular grid of
    network-input points x_j = origin[0] + step[0] j, y_i = origin[1] + step[1] i ->
    (C, H, W) float32 (border replicated)."""
    maps = np.ascontiguousarray(maps, dtype=np.float32)
    # The cell coordinate x / stride - 0.5 is affine in j too, so one warpAffine per map does
    # the sampling: no coordinate maps to build, no channel interleaving.
    cells = np.array([[step[0] / stride, 0.0, origin[0] / stride - 0.5], [0.0, step[1] / stride, origin[1] / stride - 0.5]])
    out = np.empty((maps.shape[0],) + tuple(out_hw), dtype=np.float32)
    for c in range(maps.shape[0]):
        cv2.warpAffine(maps[c], cells, (out_hw[1], out_hw[0]), dst=out[c], flags=cv2.INTER_LINEAR | cv2.WARP_INVERSE_MAP, borderMode=cv2.BORDER_REPLICATE)
    return out


def argmax_over_zero(margins: np.ndarray) -> np.ndarray:
    """(C - 1, H, W) margins of channels 1..C-1 over channel 0 -> (H, W) uint8 index of the
    largest of (0, margins...), ties to the lowest index: the argmax of maps taken relative to
    their first channel, plane by plane in OpenCV (several times faster than np.argmax over
    axis 0 or numpy masks, and without holding the GIL)."""
    margins = np.ascontiguousarray(margins, dtype=np.float32)
    if len(margins) == 0:
        return np.zeros(margins.shape[1:], dtype=np.uint8)
    labels = cv2.compare(margins[0], 0.0, cv2.CMP_GT)  # 255 where channel 1 beats channel 0
    labels &= 1
    if len(margins) > 1:
        best = cv2.max(margins[0], 0.0)
        for c in range(1, len(margins)):
            better = cv2.compare(margins[c], best, cv2.CMP_GT)
            better &= c + 1
            cv2.max(labels, better, dst=labels)  # c + 1 is above every label so far
            if c + 1 < len(margins):
                cv2.max(best, margins[c], dst=best)
    return labels


def resize_maps(maps: np.ndarray, stride: float, out_hw: tuple[int, int]) -> np.ndarray:
    """(C, h, w) float maps of the given stride -> (C, H, W) float32 sampled at the centre of
    every input pixel: index j of the result stands for coordinate j + 0.5."""
    return sample_grid(maps, stride, (0.5, 0.5), (1.0, 1.0), out_hw)


def _local_maxima_at(values: np.ndarray, cs: np.ndarray, ys: np.ndarray, xs: np.ndarray, kernel: int) -> np.ndarray:
    """(N,) bool: is pixel (ys, xs) of map cs of `values` (C, H, W) the maximum of its k x k
    window? On a plateau only the first pixel in raster order survives (ties with earlier
    neighbours lose), and a pixel whose window is completely flat is no peak at all (constant
    maps give nothing). Only the given pixels are tested (a handful per map)."""
    r = kernel // 2
    _, h, w = values.shape
    centre = values[cs, ys, xs]
    is_max = np.ones(len(ys), dtype=bool)
    any_lower = np.zeros(len(ys), dtype=bool)
    for dy in range(-r, r + 1):
        for dx in range(-r, r + 1):
            if dy == 0 and dx == 0:
                continue
            y, x = ys + dy, xs + dx
            inside = (y >= 0) & (y < h) & (x >= 0) & (x < w)  # beyond the map: neither higher nor lower
            neighbour = values[cs, np.minimum(np.maximum(y, 0), h - 1), np.minimum(np.maximum(x, 0), w - 1)]
            earlier = dy < 0 or (dy == 0 and dx < 0)
            is_max &= ~inside | ((centre > neighbour) if earlier else (centre >= neighbour))
            any_lower |= inside & (centre > neighbour)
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


# Above this many candidate pixels a dilation prefilters them before the exact tie rules;
# below, testing them all directly is cheaper than dilating every map.
PREFILTER_ABOVE = 512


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
    heatmap = np.asarray(heatmap, dtype=np.float32)
    if heatmap.ndim != 2:
        raise ValueError(f"find_peaks expects an (H, W) map, got shape {heatmap.shape}")
    return find_peaks_per_map(heatmap[None], threshold, top_k, kernel, min_distance, refine)[0]


def find_peaks_per_map(
    maps: np.ndarray,
    threshold: float,
    top_k: int | None = None,
    kernel: int = 3,
    min_distance: float = 0.0,
    refine: bool = True,
) -> list[np.ndarray]:
    """(C, H, W) maps -> per map the (N, 3) peaks of `find_peaks`, all maps in one vectorised
    pass (the per-call overhead of numpy, not the arithmetic, dominates on small maps)."""
    if kernel < 1 or kernel % 2 == 0:
        raise ValueError(f"NMS kernel must be a positive odd number, got {kernel}")
    maps = np.asarray(maps, dtype=np.float32)
    if maps.ndim != 3:
        raise ValueError(f"find_peaks_per_map expects (C, H, W) maps, got shape {maps.shape}")
    values = finite_or(maps, -np.inf)
    plane = values.shape[1] * values.shape[2]
    flat = np.flatnonzero(values > threshold)  # a few thousand of the pixels at most; faster than a 3-D nonzero
    if len(flat) > PREFILTER_ABOVE:
        # Only pixels that reach the maximum of their window can be peaks: a dilation (cheap
        # in OpenCV) of the maps that have candidates leaves a handful for the exact tie rules.
        element = np.ones((kernel, kernel), np.uint8)
        window_max = np.empty_like(values)
        per_map = np.diff(np.searchsorted(flat, np.arange(len(values) + 1) * plane))  # flat is sorted
        for c in np.flatnonzero(per_map):
            cv2.dilate(values[c], element, dst=window_max[c], borderType=cv2.BORDER_REPLICATE)
        flat = flat[values.ravel()[flat] >= window_max.ravel()[flat]]
    if not len(flat):  # the usual case for most maps: skip the per-candidate work
        return [np.zeros((0, 3), np.float32) for _ in range(len(values))]
    cs, rest = np.divmod(flat, plane)
    ys, xs = np.divmod(rest, values.shape[2])
    keep = _local_maxima_at(values, cs, ys, xs, kernel)
    cs, ys, xs = cs[keep], ys[keep], xs[keep]
    scores = values[cs, ys, xs]
    order = np.lexsort((-scores, cs))  # by map, then best first (stable for equal scores)
    cs, ys, xs, scores = cs[order], ys[order], xs[order], scores[order]
    fx = xs.astype(np.float32)
    fy = ys.astype(np.float32)
    if refine and len(xs):
        _, h, w = values.shape

        def at(y: np.ndarray, x: np.ndarray) -> np.ndarray:  # edge-replicated, non-finite as 0
            v = values[cs, np.minimum(np.maximum(y, 0), h - 1), np.minimum(np.maximum(x, 0), w - 1)]
            return np.where(np.isfinite(v), v, 0.0)

        fx += _parabola_offset(at(ys, xs - 1), scores, at(ys, xs + 1))
        fy += _parabola_offset(at(ys - 1, xs), scores, at(ys + 1, xs))
    peaks = np.stack([fx, fy, scores], axis=1).astype(np.float32)
    bounds = np.searchsorted(cs, np.arange(len(values) + 1))
    out = []
    for c in range(len(values)):
        found = suppress_close(peaks[bounds[c] : bounds[c + 1]], min_distance)
        out.append(found[:top_k] if top_k is not None else found)
    return out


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
    strip = labels[:, columns]
    is_field = np.zeros(strip.shape, dtype=bool)
    for i in field_ids:  # one compare per class: several times faster than np.isin
        is_field |= strip == i
    has_field = is_field.any(axis=0)
    top = is_field.argmax(axis=0)
    return np.stack([columns[has_field], top[has_field]], axis=1).astype(np.float32)
