"""Bounded decoding: an image above a pixel limit is refused from its header, before a byte of
it is decoded (a 389 KB PNG of 20000x20000 would take 7 GB).

In: encoded bytes (JPEG, PNG, BMP) or a file path. Out: the decoded BGR image, None when the
bytes cannot be decoded, or ImageTooLarge naming the size and the limit. The limit is
MAX_PIXELS (50 MP; the environment variable UNIFIED_NET_MAX_PIXELS sets another). Other formats
(WebP, TIFF, ...) are decoded under OpenCV's own limit (1 GP) only.

`decode_reduced` decodes a JPEG at 1/2, 1/4 or 1/8 of its size where the consumer scales it
down that far anyway (libjpeg's DCT scaling: a fraction of the time and memory), and then the
limit applies to the pixels decoded.
"""

from __future__ import annotations

import os
import struct
from collections.abc import Callable
from pathlib import Path

import cv2
import numpy as np

MAX_PIXELS = int(float(os.environ.get("UNIFIED_NET_MAX_PIXELS", 50_000_000)))
# The file suffixes (lower case) that count as images wherever a folder is listed: training
# sources (data.sources) and inference image folders (image_sources).
IMAGE_SUFFIXES = (".jpg", ".jpeg", ".png", ".bmp", ".webp", ".tif", ".tiff")

_SOF = set(range(0xC0, 0xD0)) - {0xC4, 0xC8, 0xCC}  # JPEG start-of-frame markers (not DHT/JPG/DAC)


class ImageTooLarge(ValueError):
    """An image whose header declares more pixels than MAX_PIXELS."""


def encoded_size(data: bytes) -> tuple[int, int] | None:
    """(width, height) from a PNG, JPEG or BMP header, or None for other or broken data."""
    if data[:8] == b"\x89PNG\r\n\x1a\n" and len(data) >= 24:
        return struct.unpack(">II", data[16:24])
    if data[:2] == b"BM" and len(data) >= 26:
        w, h = struct.unpack("<ii", data[18:26])
        return abs(w), abs(h)
    if data[:2] == b"\xff\xd8":
        i = 2
        while i + 9 <= len(data):
            if data[i] != 0xFF:
                return None
            marker = data[i + 1]
            if marker == 0xFF:  # fill byte
                i += 1
                continue
            if marker in _SOF:
                h, w = struct.unpack(">HH", data[i + 5 : i + 9])
                return w, h
            i += 2 + struct.unpack(">H", data[i + 2 : i + 4])[0]
    return None


# The reductions libjpeg decodes directly (OpenCV passes them on as scale_denom), largest first.
_REDUCED_COLOR = {8: cv2.IMREAD_REDUCED_COLOR_8, 4: cv2.IMREAD_REDUCED_COLOR_4, 2: cv2.IMREAD_REDUCED_COLOR_2}


def check_size(data: bytes) -> None:
    """ImageTooLarge when the header declares more than MAX_PIXELS pixels."""
    _check_pixels(encoded_size(data), 1)


def _check_pixels(size: tuple[int, int] | None, factor: int) -> None:
    """ImageTooLarge when an image of `size` (w, h; None: unknown), decoded at 1/factor, has more than MAX_PIXELS."""
    if size is None:
        return
    decoded = -(-size[0] // factor) * -(-size[1] // factor)
    if decoded > MAX_PIXELS:
        reduced = f" (decoded at 1/{factor}: {_mp(decoded)})" if factor > 1 else ""
        raise ImageTooLarge(f"image of {size[0]}x{size[1]} = {_mp(size[0] * size[1])}{reduced} is above the limit of {_mp(MAX_PIXELS)} (UNIFIED_NET_MAX_PIXELS); not decoded")


def _mp(pixels: int) -> str:
    return f"{pixels / 1e6:.0f} MP" if pixels >= 10e6 else f"{pixels / 1e6:.1f} MP"


def is_jpeg(data: bytes) -> bool:
    return data[:2] == b"\xff\xd8"


def reduction(width: int, height: int, fit: Callable[[int, int], float]) -> int:
    """The largest of 8, 4, 2 (else 1) at which a JPEG of width x height, decoded that much
    smaller, is still at least the size `fit(h, w)` (its scale factor) would scale it to:
    the decoded image is then only ever scaled down, never up."""
    scale = fit(height, width)
    return next((k for k in _REDUCED_COLOR if k * scale <= 1.0), 1)


def decode_reduced(data: bytes, fit: Callable[[int, int], float] | None) -> tuple[np.ndarray | None, int, tuple[int, int] | None]:
    """Encoded bytes -> (BGR image, reduction k, original (w, h) when k > 1): a JPEG is decoded
    at 1/k of its size (pixel (x, y) of the result covers original pixels k*x .. k*x + k) where
    `fit` (original (h, w) -> the scale the consumer resizes it by) allows; other formats and
    fit None at k = 1. ImageTooLarge when even the reduced image is above the limit."""
    if not data:
        return None, 1, None
    size = encoded_size(data) if fit is not None and is_jpeg(data) else None
    factor = 1 if size is None else reduction(size[0], size[1], fit)
    if factor == 1:
        return decode(data), 1, None
    _check_pixels(size, factor)
    return cv2.imdecode(np.frombuffer(data, dtype=np.uint8), _REDUCED_COLOR[factor]), factor, size


def decode(data: bytes, flags: int = cv2.IMREAD_COLOR) -> np.ndarray | None:
    """Encoded bytes -> image (BGR for IMREAD_COLOR), None when undecodable; ImageTooLarge first."""
    if not data:
        return None
    check_size(data)
    return cv2.imdecode(np.frombuffer(data, dtype=np.uint8), flags)


def read_image(path: str | Path, flags: int = cv2.IMREAD_COLOR) -> np.ndarray | None:
    """cv2.imread with the pixel limit: None for a missing or undecodable file."""
    try:
        data = Path(path).read_bytes()
    except OSError:
        return None
    return decode(data, flags)
