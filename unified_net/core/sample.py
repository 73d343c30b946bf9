"""One training/evaluation sample: an image plus the labels of every task it carries.

Coordinates are pixels of `image`, x right, y down. A field set to None means
"this source does not label that task" (zero loss weight); an empty array means
"labelled, nothing there" (a real negative).
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace

import numpy as np


@dataclass
class Sample:
    """image: (H, W, 3) uint8 BGR (OpenCV order).

    boxes: (N, 4) float32 xyxy pixels, box_classes: N class names (see vocab.DETECTION_CLASSES);
    det_labelled: the detection classes this image labels; a labelled class without a box is a
    real negative, a class outside the set is unlabelled (e.g. bonn_ball labels only "ball").
    keypoints: (R, K, 3) float32 x, y, v (v > 0: labelled) in vocab.KEYPOINT_NAMES order.
    seg: (H, W) uint8 with vocab.SEGMENTATION_CLASSES indices, 255 = ignore.
    valid: (H, W) uint8, 1 where pose/detection targets count, 0 in unlabelled regions
    (crowd robots, augmentation padding). None = everything valid.
    """

    image: np.ndarray
    source: str = ""
    image_id: str = ""
    group: str = ""  # video / sequence id: validation splits never cut a group
    boxes: np.ndarray | None = None
    box_classes: list[str] | None = None
    det_labelled: frozenset[str] | None = None
    keypoints: np.ndarray | None = None
    seg: np.ndarray | None = None
    valid: np.ndarray | None = None
    meta: dict = field(default_factory=dict)

    @property
    def height(self) -> int:
        return int(self.image.shape[0])

    @property
    def width(self) -> int:
        return int(self.image.shape[1])

    def has_detection(self) -> bool:
        return self.det_labelled is not None and len(self.det_labelled) > 0

    def has_pose(self) -> bool:
        return self.keypoints is not None

    def has_segmentation(self) -> bool:
        return self.seg is not None

    def copy_with(self, **changes) -> "Sample":
        return replace(self, **changes)
