"""Canonical label names shared by loaders, tasks, parser, export metadata and rerun entities.

Loaders map their own label names onto these; a task picks the subset it predicts by name.
"""

DETECTION_CLASSES = ("ball", "goalpost", "robot")
SEGMENTATION_CLASSES = ("background", "field", "lines")  # index = value in a label map
SEG_IGNORE = 255

KEYPOINT_NAMES = ("head", "trunk", "right_hand", "left_hand", "right_foot", "left_foot")
# Limbs as (src, dst) keypoint indices: a star rooted at the trunk (paper, section 3).
SKELETON = ((1, 0), (1, 2), (1, 3), (1, 4), (1, 5))
# The flip order (left <-> right) follows from the names: core.labels.flip_order.
