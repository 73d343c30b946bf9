"""Small in-memory labelled scenes for core tests: a field with a line, a ball, stick robots.

make_toy_samples(n) -> list[Sample] with all three tasks labelled (image 160x128 BGR).
"""

from __future__ import annotations

import cv2
import numpy as np

from unified_net.core.labels import Boxes, Keypoints, Mask
from unified_net.core.sample import Sample
from unified_net.core.vocab import DETECTION_CLASSES, KEYPOINT_NAMES, SEGMENTATION_CLASSES


def make_toy_sample(rng: np.random.Generator, w: int = 160, h: int = 128, labels: str = "all") -> Sample:
    img = np.zeros((h, w, 3), np.uint8)
    img[:] = (90, 60, 40)
    horizon = int(rng.integers(20, 40))
    seg = np.zeros((h, w), np.uint8)
    img[horizon:] = (40, 140, 40)
    seg[horizon:] = 1
    ly = int(rng.integers(horizon + 10, h - 10))
    cv2.line(img, (0, ly), (w - 1, ly + int(rng.integers(-10, 10))), (255, 255, 255), 3)
    line_mask = np.zeros((h, w), np.uint8)
    cv2.line(line_mask, (0, ly), (w - 1, ly + 0), 1, 3)
    seg[(img[..., 0] == 255) & (img[..., 1] == 255)] = 2
    bx, by, r = float(rng.uniform(15, w - 15)), float(rng.uniform(horizon + 10, h - 15)), 6
    cv2.circle(img, (int(bx), int(by)), r, (0, 120, 255), -1)
    robots = []
    for _ in range(int(rng.integers(1, 3))):
        cx, base = float(rng.uniform(20, w - 20)), float(rng.uniform(horizon + 40, h - 4))
        trunk = (cx, base - 22)
        kps = np.array(
            [[cx, base - 36, 1], [trunk[0], trunk[1], 1], [cx - 10, base - 24, 1], [cx + 10, base - 24, 1], [cx - 6, base, 1], [cx + 6, base, 1]],
            np.float32,
        )
        for a, b in ((1, 0), (1, 2), (1, 3), (1, 4), (1, 5)):
            cv2.line(img, tuple(int(v) for v in kps[a, :2]), tuple(int(v) for v in kps[b, :2]), (30, 30, 30), 3)
        cv2.circle(img, (int(kps[0, 0]), int(kps[0, 1])), 4, (200, 200, 200), -1)
        robots.append(kps)
    kp = np.stack(robots)
    boxes = [[bx - r, by - r, bx + r, by + r]]
    classes = ["ball"]
    for k in robots:
        boxes.append([k[:, 0].min() - 3, k[:, 1].min() - 4, k[:, 0].max() + 3, k[:, 1].max()])
        classes.append("robot")
    s = Sample(image=img, source="toy", image_id=str(rng.integers(1 << 30)), group="toy")
    if labels in ("all", "det"):
        s.labels["boxes"] = Boxes(np.array(boxes, np.float32), classes, DETECTION_CLASSES)
    if labels in ("all", "pose"):
        s.labels["keypoints"] = Keypoints(kp, KEYPOINT_NAMES)
    if labels in ("all", "seg"):
        s.labels["segmentation"] = Mask(seg, SEGMENTATION_CLASSES)
    return s


def make_toy_samples(n: int, seed: int = 0, labels: str = "all") -> list[Sample]:
    rng = np.random.default_rng(seed)
    return [make_toy_sample(rng, labels=labels) for _ in range(n)]
