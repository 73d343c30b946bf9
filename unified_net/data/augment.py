"""Training augmentation: one affine per sample for the image and every label, then colour jitter.

In: a `Sample` of any size (image (h, w, 3) uint8 BGR, labels in its pixels). Out: a `Sample`
on the (out_h, out_w) canvas with every label (each by its kind, see core.labels) and `valid`
(always set: padding and content warped out of view are 0) moved by the same affine as the
image; meta["affine"] is the 2x3 matrix (original pixels -> canvas).

Coordinates follow the grid convention (see heads.common), as preprocess.Letterbox does, so the
letterbox fit is a plain scale xy * s. OpenCV samples at integer pixel centres, so the matrix
handed to cv2.warpAffine is shifted by half a pixel each side.
"""

from __future__ import annotations

import math

import cv2
import numpy as np

from unified_net.core.config import AugmentConfig
from unified_net.core.labels import to_cv
from unified_net.core.preprocess import letterbox
from unified_net.core.sample import Sample


def _translate(tx: float, ty: float) -> np.ndarray:
    return np.array([[1, 0, tx], [0, 1, ty], [0, 0, 1]], dtype=np.float64)


def warp_sample(sample: Sample, affine: np.ndarray, out_hw: tuple[int, int], flipped: bool, image: np.ndarray | None = None) -> Sample:
    """Apply a 3x3 affine (original pixels -> canvas pixels) to every label of `sample`, each
    by its kind (core.labels); `image` is the already warped image (warped here with linear
    interpolation if None). `flipped`: the affine mirrors x, so left/right keypoints swap."""
    h, w = out_hw
    cv_matrix = to_cv(affine)
    if image is None:
        image = cv2.warpAffine(sample.image, cv_matrix, (w, h), flags=cv2.INTER_LINEAR, borderMode=cv2.BORDER_CONSTANT, borderValue=0)
    valid = sample.valid if sample.valid is not None else np.ones(sample.image.shape[:2], np.uint8)
    return sample.copy_with(
        image=image,
        labels={name: label.warp(affine, out_hw, flipped) for name, label in sample.labels.items()},
        valid=cv2.warpAffine(valid, cv_matrix, (w, h), flags=cv2.INTER_NEAREST, borderMode=cv2.BORDER_CONSTANT, borderValue=0),
        meta={**sample.meta, "affine": affine[:2].astype(np.float32)},
    )


def fit_sample(sample: Sample, out_hw: tuple[int, int]) -> Sample:
    """Deterministic letterbox fit (validation, augmentation off): the image exactly as
    preprocess.letterbox places it (scaled, top-left, zero padding), labels scaled with it."""
    image, lb = letterbox(sample.image, out_hw)
    return warp_sample(sample, np.diag([lb.scale, lb.scale, 1.0]), out_hw, flipped=False, image=image)


def _motion_kernel(rng: np.random.Generator) -> np.ndarray:
    """A normalised line kernel (odd size 3-9 px) at a random angle: a camera panning or a robot walking."""
    size = int(rng.choice([3, 5, 7, 9]))
    kernel = np.zeros((size, size), np.float32)
    kernel[size // 2, :] = 1.0
    rot = cv2.getRotationMatrix2D(((size - 1) / 2, (size - 1) / 2), float(rng.uniform(0, 180)), 1.0)
    kernel = cv2.warpAffine(kernel, rot, (size, size))
    return kernel / max(float(kernel.sum()), 1e-6)


def _jitter(image: np.ndarray, cfg: AugmentConfig, rng: np.random.Generator) -> np.ndarray:
    """Brightness, contrast, saturation, hue, blur, noise on a uint8 BGR image (and, where the
    config enables them, gamma, white balance, a dim hall and motion blur)."""
    img = image.astype(np.float32)
    img *= rng.uniform(1 - cfg.brightness, 1 + cfg.brightness)
    # The hall options draw from rng only when enabled, so a recipe without them replays exactly.
    if cfg.darken > 0 and rng.random() < cfg.darken:
        img *= rng.uniform(0.35, 0.7)
    if cfg.white_balance > 0:
        img *= rng.uniform(1 - cfg.white_balance, 1 + cfg.white_balance, size=3).astype(np.float32)
    if cfg.gamma > 0:
        gamma = float(np.exp(rng.uniform(-np.log1p(cfg.gamma), np.log1p(cfg.gamma))))
        img = 255.0 * (np.clip(img, 0, 255) / 255.0) ** gamma
    grey_mean = float(img.mean())
    img = (img - grey_mean) * rng.uniform(1 - cfg.contrast, 1 + cfg.contrast) + grey_mean
    img = np.clip(img, 0, 255).astype(np.uint8)
    sat = rng.uniform(1 - cfg.saturation, 1 + cfg.saturation)
    hue = rng.uniform(-cfg.hue, cfg.hue)
    if sat != 1 or hue != 0:
        hsv = cv2.cvtColor(img, cv2.COLOR_BGR2HSV_FULL)  # hue on 0..255 = the full circle
        hsv[..., 0] = ((hsv[..., 0].astype(np.int16) + round(hue * 256)) % 256).astype(np.uint8)
        hsv[..., 1] = np.clip(hsv[..., 1].astype(np.float32) * sat, 0, 255).astype(np.uint8)
        img = cv2.cvtColor(hsv, cv2.COLOR_HSV2BGR_FULL)
    if rng.random() < cfg.blur:
        img = cv2.GaussianBlur(img, (0, 0), sigmaX=rng.uniform(0.3, 1.5))
    if cfg.motion_blur > 0 and rng.random() < cfg.motion_blur:
        img = cv2.filter2D(img, -1, _motion_kernel(rng))
    if cfg.noise > 0:
        std = rng.uniform(0, cfg.noise) * 255  # cfg.noise is the largest std, in [0, 1] units
        img = np.clip(img.astype(np.float32) + rng.normal(0, std, img.shape), 0, 255).astype(np.uint8)
    return img


class Augmenter:
    """Random affine (scale 1 = the letterbox fit or the inference size, then scale,
    rotation, translation, flip about the canvas centre) + photometric jitter; with
    cfg.enabled False only the letterbox fit."""

    def __init__(self, cfg: AugmentConfig, out_hw: tuple[int, int], seed: int, test_short_side: int | None = None):
        self.cfg = cfg
        self.out_hw = (int(out_hw[0]), int(out_hw[1]))
        self.seed = seed
        if cfg.scale_reference == "inference" and not test_short_side:
            raise ValueError("data.augment.scale_reference 'inference' needs model.input.test_short_side")
        self.test_short_side = test_short_side

    def rng(self, epoch: int, index: int) -> np.random.Generator:
        """(epoch, sample index) -> that sample's generator, seeded by (seed, epoch, index): the same whatever worker runs it."""
        return np.random.default_rng([self.seed, epoch, index])

    def random_affine(self, image_hw: tuple[int, int], rng: np.random.Generator) -> tuple[np.ndarray, bool]:
        """3x3 affine original pixels -> canvas pixels, and whether it mirrors x."""
        cfg, (out_h, out_w), (h, w) = self.cfg, self.out_hw, image_hw
        inference = cfg.scale_reference == "inference" and not (cfg.whole_share > 0 and rng.random() < cfg.whole_share)
        base = self.test_short_side / min(h, w) if inference else min(out_h / h, out_w / w)
        scale = base * rng.uniform(*cfg.scale)
        angle = math.radians(rng.uniform(-cfg.rotation, cfg.rotation))
        if inference:
            # The window roams over the whole scaled image (where it is larger than the canvas),
            # plus the translation jitter.
            roam = np.maximum(0.0, (w * scale - out_w, h * scale - out_h)) / 2
            tx, ty = rng.uniform(-1, 1, size=2) * (roam + cfg.translation * np.array([out_w, out_h]))
        else:
            tx, ty = rng.uniform(-cfg.translation, cfg.translation, size=2) * (out_w, out_h)
        flipped = bool(rng.random() < cfg.flip)
        cos, sin = math.cos(angle) * scale, math.sin(angle) * scale
        mirror = -1.0 if flipped else 1.0
        linear = np.array([[cos * mirror, -sin, 0], [sin * mirror, cos, 0], [0, 0, 1]])
        # Content centre -> canvas centre (+ translation), rotating and scaling about it.
        affine = _translate(out_w / 2 + tx, out_h / 2 + ty) @ linear @ _translate(-w / 2, -h / 2)
        return affine, flipped

    def __call__(self, sample: Sample, rng: np.random.Generator) -> Sample:
        if not self.cfg.enabled:
            return fit_sample(sample, self.out_hw)
        affine, flipped = self.random_affine(sample.image.shape[:2], rng)
        out = warp_sample(sample, affine, self.out_hw, flipped)
        return out.copy_with(image=_jitter(out.image, self.cfg, rng))
