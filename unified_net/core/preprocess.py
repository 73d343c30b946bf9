"""The one place that turns camera images into network input and maps results back.

Used by training (normalisation), the torch and ONNX Runtime runners, export and the
parser. Network input: float32 (B, 3, H, W), RGB, ImageNet mean/std, H and W multiples
of 32. Original image: (h, w, 3) uint8 BGR as OpenCV decodes it.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import cv2
import numpy as np

MEAN_RGB = np.array([0.485, 0.456, 0.406], dtype=np.float32)
STD_RGB = np.array([0.229, 0.224, 0.225], dtype=np.float32)


@dataclass(frozen=True)
class Letterbox:
    """How an original (orig_h, orig_w) image was placed on the (net_h, net_w) canvas:
    scaled by `scale` (same on both axes), top-left aligned, padded right and bottom."""

    orig_h: int
    orig_w: int
    net_h: int
    net_w: int
    scale: float

    def to_original(self, xy: np.ndarray) -> np.ndarray:
        """(..., 2) network-input pixels -> original-image pixels."""
        return np.asarray(xy, dtype=np.float32) / self.scale

    def to_network(self, xy: np.ndarray) -> np.ndarray:
        """(..., 2) original-image pixels -> network-input pixels."""
        return np.asarray(xy, dtype=np.float32) * self.scale

    def of_original(self, orig_h: int, orig_w: int, reduction: int) -> Letterbox:
        """This letterbox of an image decoded at 1/reduction of its size -> the same placement
        as a mapping from the original (orig_h, orig_w) image."""
        return Letterbox(orig_h, orig_w, self.net_h, self.net_w, self.scale / reduction)

    @property
    def content_hw(self) -> tuple[int, int]:
        """Size of the image content on the canvas (the rest is padding)."""
        return (min(self.net_h, round(self.orig_h * self.scale)), min(self.net_w, round(self.orig_w * self.scale)))

    def inside_content(self, xy: np.ndarray, slack: float) -> np.ndarray:
        """(N, 2) network-input pixels -> (N,) bool: on the image part of the canvas, with
        `slack` pixels to spare on the bottom and right edge (anchors on the image's edge)."""
        h, w = self.content_hw
        return (xy[:, 0] >= 0) & (xy[:, 1] >= 0) & (xy[:, 0] < w + slack) & (xy[:, 1] < h + slack)

    def original_pixel_grid(self) -> tuple[tuple[float, float], tuple[float, float]]:
        """The network-input coordinates of the original image's pixel centres as a regular
        grid: (origin (x, y) of pixel (0, 0), step (x, y) per pixel)."""
        (x0, y0), (x1, y1) = self.to_network(np.array([[0.5, 0.5], [1.5, 1.5]]))
        return (float(x0), float(y0)), (float(x1 - x0), float(y1 - y0))


MAX_ASPECT = 8  # long side / short side of an image the network is run on


def fit_size(orig_h: int, orig_w: int, short_side: int = 384, multiple: int = 64) -> tuple[int, int]:
    """Test-time input size (net_h, net_w) as in the paper: short side `short_side`, the long
    side rounded up to `multiple` (640x480 -> 512x384)."""
    if orig_h <= 0 or orig_w <= 0:
        raise ValueError(f"image size must be positive, got {orig_w}x{orig_h}")
    if max(orig_h, orig_w) > MAX_ASPECT * min(orig_h, orig_w):
        # Scaled to the short side, a 10x1000 strip would become a 384x38400 input (gigabytes).
        raise ValueError(f"image of {orig_w}x{orig_h}: sides more than {MAX_ASPECT}:1 apart; not a camera frame")
    scale = short_side / min(orig_h, orig_w)
    net_h = int(math.ceil(orig_h * scale / multiple - 1e-6) * multiple)
    net_w = int(math.ceil(orig_w * scale / multiple - 1e-6) * multiple)
    return max(net_h, multiple), max(net_w, multiple)


def fit_scale(orig_h: int, orig_w: int, short_side: int = 384) -> float:
    """The factor letterboxing scales an (orig_h, orig_w) image by onto its fit_size input."""
    net_h, net_w = fit_size(orig_h, orig_w, short_side)
    return min(net_h / orig_h, net_w / orig_w)


def letterbox(image: np.ndarray, net_hw: tuple[int, int]) -> tuple[np.ndarray, Letterbox]:
    """(h, w, 3) uint8 -> (net_h, net_w, 3) uint8 canvas with the image scaled to fit, keeping
    its aspect ratio, top-left aligned, padded with zeros; plus the mapping back."""
    if image is None or image.ndim != 3 or image.shape[2] != 3:
        raise ValueError(f"expected an (H, W, 3) image, got {None if image is None else image.shape}")
    h, w = image.shape[:2]
    net_h, net_w = net_hw
    scale = min(net_h / h, net_w / w)
    nh, nw = min(net_h, round(h * scale)), min(net_w, round(w * scale))
    if (nh, nw) == (h, w):
        resized = image
    else:
        # Bilinear (what training's augmentation warps use) down to half size; below that it
        # would skip pixels and alias, so area averaging takes over.
        interp = cv2.INTER_AREA if scale < 0.5 else cv2.INTER_LINEAR
        resized = cv2.resize(image, (nw, nh), interpolation=interp)
    if (nh, nw) == (net_h, net_w):
        canvas = np.ascontiguousarray(resized)
    else:
        canvas = np.zeros((net_h, net_w, 3), dtype=np.uint8)
        canvas[:nh, :nw] = resized
    return canvas, Letterbox(h, w, net_h, net_w, float(scale))


# Per channel, the normalised value of every uint8 level: one table lookup per pixel replaces
# the convert / scale / subtract / divide / transpose passes (the hot path of inference).
_LEVELS = np.arange(256, dtype=np.float32) * np.float32(1.0 / 255.0)
_RGB_LUT = [((_LEVELS - MEAN_RGB[c]) / STD_RGB[c]).reshape(256, 1) for c in range(3)]  # per RGB channel, (256, 1) float32


def normalize(images_bgr: np.ndarray) -> np.ndarray:
    """(B, H, W, 3) or (H, W, 3) uint8 BGR -> (B, 3, H, W) float32 normalised RGB."""
    if images_bgr.ndim == 3:
        images_bgr = images_bgr[None]
    out = np.empty((images_bgr.shape[0], 3) + images_bgr.shape[1:3], dtype=np.float32)
    for b, image in enumerate(images_bgr):
        # OpenCV's split and lookup run without holding the GIL (numpy's take does not), so
        # the decode thread does not stall the parse thread working beside it.
        for c, plane in enumerate(cv2.split(np.ascontiguousarray(image))):  # BGR plane c is RGB channel 2 - c
            cv2.LUT(plane, _RGB_LUT[2 - c], dst=out[b, 2 - c])
    return out


def prepare(image: np.ndarray, short_side: int = 384, net_hw: tuple[int, int] | None = None) -> tuple[np.ndarray, Letterbox]:
    """One original BGR image -> ((1, 3, H, W) float32 network input, Letterbox)."""
    if net_hw is None:
        net_hw = fit_size(image.shape[0], image.shape[1], short_side)
    canvas, lb = letterbox(image, net_hw)
    return normalize(canvas), lb
