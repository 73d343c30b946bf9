"""Metrics: COCO keypoint AP (coco_pose), detection precision/recall/F1 and box AP
(detection), segmentation IoU (segmentation); decoded results and ground truth in, numbers out.
Running a model over data is unified_net.evaluation's.

All metrics are fractions in [0, 1]; None where a metric is undefined (no ground truth)."""


class EvaluationError(ValueError):
    """Input that cannot be evaluated (empty annotation file, predictions for unknown images,
    a checkpoint without the task); the message says what and where."""


def pct(value: float | None) -> str:
    """A fraction as a 5-character percentage for reports; "  -  " where undefined."""
    return "  -  " if value is None else f"{100 * value:5.1f}"
