"""Evaluation: COCO keypoint AP (coco_pose), detection precision/recall/F1 and box AP
(detection), segmentation IoU (segmentation), and the checkpoint-level `run.evaluate`.

All metrics are fractions in [0, 1]; None where a metric is undefined (no ground truth)."""


class EvaluationError(ValueError):
    """Input that cannot be evaluated (empty annotation file, predictions for unknown images,
    a checkpoint without the task); the message says what and where."""
