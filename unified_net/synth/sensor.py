"""The camera sensor's effects on a drawn frame: motion blur, vignetting, sensor noise.

In: image (H, W, 3) float32 BGR, white-balanced, the World (vignette strength, noise standard
deviation in 0-255 units), the motion blur as (length px, angle rad) or None and a numpy
Generator (draws the noise window). Out: image (H, W, 3) uint8 BGR.
"""

from __future__ import annotations

import math
from functools import lru_cache

import cv2
import numpy as np

from unified_net.synth.world import World


@lru_cache(maxsize=8)
def _radial_map(w: int, h: int) -> np.ndarray:
    """(h, w) float32 squared distance of each pixel centre from the image centre, in units of
    half the image width (the vignetting profile; cached per size)."""
    x = (np.arange(w, dtype=np.float32) + 0.5 - w / 2) / (w / 2)
    y = (np.arange(h, dtype=np.float32) + 0.5 - h / 2) / (w / 2)
    return x[None, :] ** 2 + y[:, None] ** 2


_NOISE_CHUNK = 1 << 20
_NOISE_UNIT = 25  # noise bank values are int8 in units of 1/25 standard deviation (range +-5 sd)


@lru_cache(maxsize=64)
def _noise_chunk(index: int) -> np.ndarray:
    """Chunk `index` of the noise bank: _NOISE_CHUNK int8 values, seeded Gaussian times _NOISE_UNIT."""
    normal = np.random.default_rng([1234, index]).standard_normal(_NOISE_CHUNK)
    return np.clip(np.round(normal * _NOISE_UNIT), -127, 127).astype(np.int8)


@lru_cache(maxsize=4)
def _noise_bank(chunks: int) -> np.ndarray:
    """The first `chunks` noise chunks end to end, (chunks * _NOISE_CHUNK,) int8."""
    return np.concatenate([_noise_chunk(i) for i in range(chunks)])


def _sensor_noise(n: int, rng: np.random.Generator) -> np.ndarray:
    """n unit Gaussian values times _NOISE_UNIT, int8: a random window of a fixed bank
    (drawing fresh normals for every pixel costs more than the rest of the frame; int8 keeps
    the bank a quarter of the memory traffic of float32, with steps of 1/25 sd). The bank is
    made of seeded chunks, so its content never depends on which sizes were asked for before."""
    bank = _noise_bank(max(4, -(-n // _NOISE_CHUNK) + 1))
    start = int(rng.integers(0, len(bank) - n))
    return bank[start:start + n]


def finish(image: np.ndarray, world: World, blur: tuple[float, float] | None, rng: np.random.Generator) -> np.ndarray:
    """Motion blur, vignetting, sensor noise: (H, W, 3) float32 BGR, white-balanced -> uint8 BGR."""
    if blur is not None and blur[0] >= 1.5:
        length, angle = blur
        k = int(math.ceil(length)) | 1
        kernel = np.zeros((k, k), np.float32)
        c = k // 2
        dxl, dyl = math.cos(angle) * length / 2, math.sin(angle) * length / 2
        cv2.line(kernel, (int(round((c - dxl) * 16)), int(round((c - dyl) * 16))), (int(round((c + dxl) * 16)), int(round((c + dyl) * 16))), 1.0, 1, cv2.LINE_AA, 4)
        kernel /= kernel.sum()
        image = cv2.filter2D(image, -1, kernel, borderType=cv2.BORDER_REFLECT)
    h, w = image.shape[:2]
    if world.vignette > 0.02:  # (the white balance is already in every drawn colour)
        radial = _radial_map(w, h)
        cv2.multiply(image, cv2.cvtColor(cv2.addWeighted(radial, -world.vignette, radial, 0.0, 1.0), cv2.COLOR_GRAY2BGR), dst=image)
    noise = _sensor_noise(image.size, rng).reshape(image.shape)
    cv2.addWeighted(image, 1.0, noise, world.noise_std / _NOISE_UNIT, 0.0, dst=image, dtype=cv2.CV_32F)
    return cv2.convertScaleAbs(image)  # noise below 0 folds back to a small positive value
