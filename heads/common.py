"""Pieces shared by the heads: the output conv block, grid coordinates, mask pooling.

Grid convention (all codecs and the parser): output cell (row i, col j) of a map at stride s
is centred on input pixel ((j + 0.5) * s - 0.5, (i + 0.5) * s - 0.5), with pixel centres at
integer coordinates; this is what bilinear upsampling with align_corners=False assumes.
"""

from __future__ import annotations

import numpy as np
import torch
from torch import nn


def output_conv(in_ch: int, out_ch: int) -> nn.Sequential:
    """BN -> ReLU -> 3x3 conv: the paper's head block (linear output, no activation)."""
    return nn.Sequential(nn.BatchNorm2d(in_ch), nn.ReLU(inplace=True), nn.Conv2d(in_ch, out_ch, 3, 1, 1))


def cell_centres(n: int, stride: int) -> np.ndarray:
    """(n,) input-pixel coordinates of the centres of n output cells at `stride`."""
    return (np.arange(n, dtype=np.float32) + 0.5) * stride - 0.5


def pixel_to_cell(xy: np.ndarray, stride: int) -> np.ndarray:
    return (np.asarray(xy, dtype=np.float32) + 0.5) / stride - 0.5


def cell_to_pixel(uv: np.ndarray, stride: int) -> np.ndarray:
    return (np.asarray(uv, dtype=np.float32) + 0.5) * stride - 0.5


def pool_mask(valid: np.ndarray | None, hw: tuple[int, int], stride: int) -> np.ndarray:
    """(H, W) uint8 validity at input resolution -> (1, H/s, W/s) float32, 1 where the whole
    cell is valid (a cell touching an unlabelled region is masked out)."""
    h, w = hw
    if valid is None:
        return np.ones((1, h // stride, w // stride), np.float32)
    v = valid[: (h // stride) * stride, : (w // stride) * stride].reshape(h // stride, stride, w // stride, stride)
    return v.min(axis=(1, 3)).astype(np.float32)[None]


def gaussian_peaks(centres: np.ndarray, sigmas: np.ndarray, hw: tuple[int, int]) -> np.ndarray:
    """Max over Gaussians exp(-d^2 / 2 sigma^2) placed at `centres` (N, 2) in cell units,
    one sigma (cells) each -> (h, w) float32. Evaluated in a 3-sigma window per centre."""
    h, w = hw
    out = np.zeros((h, w), np.float32)
    for (cx, cy), s in zip(centres, sigmas):
        r = int(np.ceil(3 * s))
        x0, x1 = max(0, int(np.floor(cx)) - r), min(w, int(np.ceil(cx)) + r + 1)
        y0, y1 = max(0, int(np.floor(cy)) - r), min(h, int(np.ceil(cy)) + r + 1)
        if x0 >= x1 or y0 >= y1:
            continue
        xs = np.arange(x0, x1, dtype=np.float32) - cx
        ys = np.arange(y0, y1, dtype=np.float32) - cy
        g = np.exp(-(ys[:, None] ** 2 + xs[None, :] ** 2) / (2 * s * s))
        np.maximum(out[y0:y1, x0:x1], g, out=out[y0:y1, x0:x1])
    return out


def local_peaks(heatmap: np.ndarray, threshold: float, kernel: int = 3) -> list[tuple[float, float, float]]:
    """(h, w) map -> [(score, u, v)] local maxima >= threshold with a centroid sub-cell refinement
    over the 3x3 neighbourhood; u, v in cell units. NaN-safe (NaN never peaks)."""
    m = np.nan_to_num(np.asarray(heatmap, np.float32), nan=-np.inf)
    t = torch.from_numpy(m)[None, None]
    pooled = torch.nn.functional.max_pool2d(t, kernel, 1, kernel // 2)[0, 0].numpy()
    ys, xs = np.nonzero((m >= pooled) & (m >= threshold) & np.isfinite(m))
    peaks = []
    h, w = m.shape
    for y, x in zip(ys, xs):
        y0, y1, x0, x1 = max(0, y - 1), min(h, y + 2), max(0, x - 1), min(w, x + 2)
        patch = np.clip(m[y0:y1, x0:x1], 0, None)
        total = patch.sum()
        if total > 0:
            gy, gx = np.mgrid[y0:y1, x0:x1]
            u, v = float((patch * gx).sum() / total), float((patch * gy).sum() / total)
        else:
            u, v = float(x), float(y)
        peaks.append((float(m[y, x]), u, v))
    peaks.sort(key=lambda p: -p[0])
    return peaks


def masked_mean(per_sample: torch.Tensor, weight: torch.Tensor) -> torch.Tensor:
    """Weighted mean of per-sample losses, normalised by the weight sum (0 when no weight).
    Unlabelled samples (weight 0) contribute exactly zero, even when their loss is not finite."""
    per_sample = torch.where(weight > 0, per_sample, torch.zeros_like(per_sample))
    return (per_sample * weight).sum() / weight.sum().clamp(min=1e-6)
