"""Bounded decoding: an image above a pixel limit is refused from its header, before a byte of
it is decoded (a 389 KB PNG of 20000x20000 would take 7 GB).

In: encoded bytes (JPEG, PNG, BMP, TIFF, WebP, ...) or a file path. Out: the decoded BGR image,
None when the bytes cannot be decoded, or ImageTooLarge naming the size and the limit. The limit
is MAX_PIXELS (50 MP; the environment variable UNIFIED_NET_MAX_PIXELS sets another).

The size comes from the header: PNG and BMP from their fixed fields, JPEG from a walk over its
markers as libjpeg reads them (standalone markers such as TEM and RSTn carry no length), other
formats from Pillow's lazy open (header only). Where no size can be read, a JPEG is asked of the
decoder itself (libjpeg decoding at 1/8, a 64th of the memory), and other data is not decoded
(None, as undecodable): a marker the walk does not know must not skip the check.

`decode_reduced` decodes a JPEG at 1/2, 1/4 or 1/8 of its size where the consumer scales it
down that far anyway (libjpeg's DCT scaling: a fraction of the time and memory). The limit
still applies to the original size: results (the segmentation map, the parser's sampling
grids) are made at the original resolution, 10 bytes a pixel and more.
"""

from __future__ import annotations

import io
import os
import struct
import threading
from collections.abc import Callable
from pathlib import Path

import cv2
import numpy as np
from PIL import Image, UnidentifiedImageError

MAX_PIXELS = int(float(os.environ.get("UNIFIED_NET_MAX_PIXELS", 50_000_000)))
# The file suffixes (lower case) that count as images wherever a folder is listed: training
# sources (data.sources) and inference image folders (image_sources).
IMAGE_SUFFIXES = (".jpg", ".jpeg", ".png", ".bmp", ".webp", ".tif", ".tiff")

_SOF = set(range(0xC0, 0xD0)) - {0xC4, 0xC8, 0xCC}  # JPEG start-of-frame markers (not DHT/JPG/DAC)
_STANDALONE = {0x01, 0xD8} | set(range(0xD0, 0xD8))  # TEM, SOI, RST0-7: markers without a length field


class ImageTooLarge(ValueError):
    """An image whose header declares more pixels than MAX_PIXELS."""


_PILLOW_LIMIT = threading.Lock()  # decode threads: one changes Pillow's limit at a time


def encoded_size(data: bytes) -> tuple[int, int] | None:
    """(width, height) from the image's header (nothing decoded), or None where none can be read."""
    if data[:8] == b"\x89PNG\r\n\x1a\n" and len(data) >= 24:
        return struct.unpack(">II", data[16:24])
    if data[:2] == b"BM" and len(data) >= 26:
        w, h = struct.unpack("<ii", data[18:26])
        return abs(w), abs(h)
    if is_jpeg(data):
        return _jpeg_size(data)
    # Pillow's open reads the header only; its own bomb limit is lifted for it so that the
    # size it reads is the real one (ours, far lower, is checked on it).
    with _PILLOW_LIMIT:
        pillow_limit, Image.MAX_IMAGE_PIXELS = Image.MAX_IMAGE_PIXELS, None
        try:
            with Image.open(io.BytesIO(data)) as im:
                return im.size
        except (UnidentifiedImageError, OSError, SyntaxError, ValueError, struct.error):
            return None
        finally:
            Image.MAX_IMAGE_PIXELS = pillow_limit


def _jpeg_size(data: bytes) -> tuple[int, int] | None:
    """(width, height) of the first start-of-frame segment, walking the markers as libjpeg does."""
    i = 2
    while i + 4 <= len(data):
        if data[i] != 0xFF:
            return None
        marker = data[i + 1]
        if marker == 0xFF:  # fill byte
            i += 1
        elif marker in _STANDALONE:
            i += 2
        elif marker in _SOF:
            if i + 9 > len(data):
                return None
            h, w = struct.unpack(">HH", data[i + 5 : i + 9])
            return w, h
        else:
            i += 2 + struct.unpack(">H", data[i + 2 : i + 4])[0]
    return None


def decoded_size(data: bytes) -> tuple[int, int] | None:
    """The size where the header gives none: a JPEG decoded at 1/8 by libjpeg itself (its
    dimensions are ceil(w / 8) x ceil(h / 8), so the original is within 8 pixels: the upper
    bound is returned); None when libjpeg cannot decode it either, and for any other data
    (never decoded without a known size: it would be decoded with no bound)."""
    if not is_jpeg(data):
        return None
    small = cv2.imdecode(np.frombuffer(data, dtype=np.uint8), cv2.IMREAD_REDUCED_GRAYSCALE_8)
    return None if small is None else (small.shape[1] * 8, small.shape[0] * 8)


# The reductions libjpeg decodes directly (OpenCV passes them on as scale_denom), largest first.
_REDUCED_COLOR = {8: cv2.IMREAD_REDUCED_COLOR_8, 4: cv2.IMREAD_REDUCED_COLOR_4, 2: cv2.IMREAD_REDUCED_COLOR_2}


def image_size(data: bytes) -> tuple[int, int] | None:
    """(width, height) from the header, else as the decoder sees it (see decoded_size); None: undecodable."""
    size = encoded_size(data)
    return size if size is not None else decoded_size(data)


def check_size(data: bytes) -> bool:
    """ImageTooLarge when the image has more than MAX_PIXELS pixels; False when it is not to be
    decoded (no size can be read)."""
    size = image_size(data)
    check_pixels(size)
    return size is not None


def check_pixels(size: tuple[int, int] | None) -> None:
    """ImageTooLarge when an image of `size` (w, h; None: unknown) has more than MAX_PIXELS."""
    if size is not None and size[0] * size[1] > MAX_PIXELS:
        raise ImageTooLarge(f"image of {size[0]}x{size[1]} = {_mp(size[0] * size[1])} is above the limit of {_mp(MAX_PIXELS)} (UNIFIED_NET_MAX_PIXELS); not decoded")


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
    fit None at k = 1. ImageTooLarge when the image is above the limit (see the module docstring)."""
    if not data:
        return None, 1, None
    size = image_size(data)  # read once: the header walk (or libjpeg's 1/8 look) is per frame
    check_pixels(size)
    if size is None:
        return None, 1, None
    factor = reduction(size[0], size[1], fit) if fit is not None and is_jpeg(data) else 1
    flags = _REDUCED_COLOR[factor] if factor > 1 else cv2.IMREAD_COLOR
    return cv2.imdecode(np.frombuffer(data, dtype=np.uint8), flags), factor, size if factor > 1 else None


def decode(data: bytes, flags: int = cv2.IMREAD_COLOR) -> np.ndarray | None:
    """Encoded bytes -> image (BGR for IMREAD_COLOR), None when undecodable; ImageTooLarge first."""
    if not data or not check_size(data):
        return None
    return cv2.imdecode(np.frombuffer(data, dtype=np.uint8), flags)


def read_image(path: str | Path, flags: int = cv2.IMREAD_COLOR) -> np.ndarray | None:
    """cv2.imread with the pixel limit: None for a missing or undecodable file."""
    try:
        data = Path(path).read_bytes()
    except OSError:
        return None
    return decode(data, flags)
