"""Pieces shared by the heads: the output conv block, grid coordinates, mask pooling.

Grid convention (stated here only; codecs, augmentation, parser and the synthetic renderer
follow it): coordinates (x, y) are continuous, pixel (i, j) (row i, column j) covers
[j, j + 1) x [i, i + 1) and is centred on (j + 0.5, i + 0.5), so scaling an image scales
coordinates. Output cell (row i, col j) of a map at stride s covers input pixels
[j s, (j + 1) s) x [i s, (i + 1) s) and is centred on ((j + 0.5) s, (i + 0.5) s), which is also
what bilinear upsampling with align_corners=False assumes.
"""

from __future__ import annotations

import numpy as np
import torch
from torch import nn

from heads.decoding import input_to_cell as pixel_to_cell  # noqa: F401  (one convention, one place)


def limb_channels(encoding: str, num_limbs: int) -> int:
    """Channels of the limb maps: one heatmap per limb, or an (x, y) PAF pair."""
    return num_limbs * (2 if encoding == "paf" else 1)


def output_conv(in_ch: int, out_ch: int) -> nn.Sequential:
    """BN -> ReLU -> 3x3 conv: the paper's head block (linear output, no activation)."""
    return nn.Sequential(nn.BatchNorm2d(in_ch), nn.ReLU(inplace=True), nn.Conv2d(in_ch, out_ch, 3, 1, 1))


def cell_centres(n: int, stride: int) -> np.ndarray:
    """(n,) input-pixel coordinates of the centres of n output cells at `stride`."""
    return (np.arange(n, dtype=np.float32) + 0.5) * stride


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


def masked_mean(per_sample: torch.Tensor, weight: torch.Tensor) -> torch.Tensor:
    """Weighted mean of per-sample losses, normalised by the weight sum (0 when no weight).
    Unlabelled samples (weight 0) contribute exactly zero, even when their loss is not finite."""
    per_sample = torch.where(weight > 0, per_sample, torch.zeros_like(per_sample))
    return (per_sample * weight).sum() / weight.sum().clamp(min=1e-6)


# Logit of the focal heads' prior (CenterNet): an untrained head predicts p = 0.1 everywhere, so
# the first steps are not swamped by the loss of millions of confident background cells.
FOCAL_PRIOR_BIAS = -2.19


def heatmap_peaks(target: torch.Tensor, min_value: float = 0.3) -> torch.Tensor:
    """(B, C, h, w) Gaussian target maps -> float mask of their peaks: the cells that hold the
    maximum of their 3x3 window. An object's centre lies between cells, so its Gaussian rarely
    reaches exactly 1; the local maximum is the cell nearest to it."""
    window = torch.nn.functional.max_pool2d(target, 3, 1, 1)
    return ((target >= window) & (target > min_value)).to(target.dtype)


def focal_loss(pred: torch.Tensor, target: torch.Tensor, mask: torch.Tensor, alpha: float = 2.0, beta: float = 4.0) -> torch.Tensor:
    """Penalty-reduced focal loss (CornerNet / CenterNet) on probabilities.

    pred, target: (B, C, h, w), pred in (0, 1), target Gaussians with peaks near 1; mask
    (B, 1, h, w), 0 = not counted -> (B, C) loss per map: summed over cells and divided by the
    map's number of peaks (at least 1, so a map without objects still learns "nothing here").
    """
    p = pred.clamp(1e-4, 1 - 1e-4)
    pos = heatmap_peaks(target)
    pos_term = torch.log(p) * (1 - p) ** alpha * pos
    neg_term = torch.log1p(-p) * p**alpha * (1 - target) ** beta * (1 - pos)
    per_map = -(mask * (pos_term + neg_term)).sum((2, 3))
    return per_map / (mask * pos).sum((2, 3)).clamp(min=1.0)


def weighted_mse(pred: torch.Tensor, target: torch.Tensor, mask: torch.Tensor, foreground_weight: float) -> torch.Tensor:
    """(B, C, h, w) maps, (B, 1, h, w) mask -> (B, C) mean of (1 + fw * target) (pred - target)^2:
    MSE whose few foreground cells weigh as much as the many background ones at fw ~ 1/share."""
    return (mask * (1 + foreground_weight * target) * (pred - target) ** 2).mean((2, 3))
