"""Display colours (RGB 0-255) of the vocabulary classes, shared by the rerun and MCAP
annotation writers so that both viewers show the same overlays."""

from __future__ import annotations

DETECTION_COLORS = {
    "ball": (255, 64, 64),
    "goalpost": (255, 230, 40),
    "robot": (40, 160, 255),
}
FALLBACK_COLOR = (200, 200, 200)
SEGMENTATION_COLORS = {
    "background": (0, 0, 0, 0),  # transparent: only field and lines are drawn over the image
    "field": (40, 200, 60, 255),
    "lines": (255, 255, 255, 255),
}
POSE_COLOR = (255, 120, 0)
BOUNDARY_COLOR = (255, 0, 255)


def detection_color(cls: str) -> tuple[int, int, int]:
    return DETECTION_COLORS.get(cls, FALLBACK_COLOR)
