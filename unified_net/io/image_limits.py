"""Bounded decoding: an image above a pixel limit is refused from its header, before a byte of
it is decoded (a 389 KB PNG of 20000x20000 would take 7 GB).

In: encoded bytes (JPEG, PNG, BMP) or a file path. Out: the decoded BGR image, None when the
bytes cannot be decoded, or ImageTooLarge naming the size and the limit. The limit is
MAX_PIXELS (50 MP; the environment variable UNIFIED_NET_MAX_PIXELS sets another). Other formats
(WebP, TIFF, ...) are decoded under OpenCV's own limit (1 GP) only.
"""

from __future__ import annotations

import os
import struct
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


def check_size(data: bytes) -> None:
    """ImageTooLarge when the header declares more than MAX_PIXELS pixels."""
    size = encoded_size(data)
    if size is not None and size[0] * size[1] > MAX_PIXELS:
        raise ImageTooLarge(f"image of {size[0]}x{size[1]} = {size[0] * size[1] / 1e6:.0f} MP is above the limit of {MAX_PIXELS / 1e6:.0f} MP (UNIFIED_NET_MAX_PIXELS); not decoded")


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
