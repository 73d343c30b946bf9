"""Process-wide allocator setting for per-frame work (inference, benchmark).

Every frame allocates the same few-megabyte arrays (network input, output maps, upsampled
segmentation). glibc serves blocks above its mmap threshold (128 KiB at first) with fresh
mmaps, and the kernel then page-faults and zeroes every page on first touch: about half of
the preprocessing time at 640x480. Raising the threshold and the trim limit keeps freed blocks
in the heap for the next frame instead.
"""

from __future__ import annotations

import ctypes
import ctypes.util
import sys

M_TRIM_THRESHOLD = -1
M_MMAP_THRESHOLD = -3
MMAP_THRESHOLD = 32 * 1024 * 1024  # glibc's upper limit on 64-bit systems
TRIM_THRESHOLD = 256 * 1024 * 1024  # keep up to this much freed memory for reuse


def reuse_freed_memory() -> bool:
    """Make glibc keep and reuse freed blocks of up to 32 MiB (no per-frame page faults).
    In: nothing. Out: True when applied; False off Linux/glibc, where it is a no-op."""
    if not sys.platform.startswith("linux"):
        return False
    try:
        libc = ctypes.CDLL(ctypes.util.find_library("c") or "libc.so.6")
        return bool(libc.mallopt(M_MMAP_THRESHOLD, MMAP_THRESHOLD)) and bool(libc.mallopt(M_TRIM_THRESHOLD, TRIM_THRESHOLD))
    except (OSError, AttributeError):  # another C library (musl has no mallopt)
        return False
