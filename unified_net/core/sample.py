"""One training/evaluation sample: an image plus its labels, by name and geometric kind.

Coordinates are pixels of `image`, x right, y down. A label name missing from `labels`
means "this source does not label it" (zero loss weight for the tasks that read it); a label
with nothing in it means "labelled, nothing there" (a real negative).
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace

import numpy as np

from unified_net.core.labels import Label


@dataclass
class Sample:
    """image: (H, W, 3) uint8 BGR (OpenCV order).

    labels: label name -> `core.labels` Boxes / Points / Keypoints / Mask. The built-in
    loaders write "boxes" (ball, goal post, robot boxes), "keypoints" (robot poses) and
    "segmentation" (field / line masks); the tasks read the names their `labels` option gives.
    valid: (H, W) uint8, 1 where pose/detection targets count, 0 in unlabelled regions
    (crowd robots, augmentation padding). None = everything valid.
    """

    image: np.ndarray
    source: str = ""
    image_id: str = ""
    group: str = ""  # video / sequence id: validation splits never cut a group
    labels: dict[str, Label] = field(default_factory=dict)
    valid: np.ndarray | None = None
    meta: dict = field(default_factory=dict)

    @property
    def height(self) -> int:
        return int(self.image.shape[0])

    @property
    def width(self) -> int:
        return int(self.image.shape[1])

    def copy_with(self, **changes) -> Sample:
        return replace(self, **changes)
