"""Dataset sources: a `SourceConfig` -> a list of `Sample`s with decoded images and labels.

In: SourceConfig (kind, path, images, split, val_fraction, split_seed, limit, options).
Out: Samples with image (H, W, 3) uint8 BGR decoded once by cv2.imread and labels by name
(core.labels): "boxes" (N, 4) float32 xyxy pixels with class names and the labelled classes
(and per-box attrs such as TORSO-21's blurred / concealed, which augmentation keeps with their
boxes), "keypoints" (R, 6, 3) float32 x, y, v in vocab.KEYPOINT_NAMES order, "segmentation"
(H, W) uint8 vocab.SEGMENTATION_CLASSES indices (255 ignore), "marks" (points); valid (H, W)
uint8. A label a source does not give is missing from `labels` (unlabelled), never "absent".

One module per kind (its format, Options model and loader): coco_keypoints, yolo, voc,
seg_masks, torso21, images, synthetic, packed; `common` holds what they share (errors,
Record -> `materialise`: split, limit, decode, bad-file counting). `load_source` picks the
loader by cfg.kind from LOADERS.
"""

from __future__ import annotations

from collections.abc import Callable

from unified_net.core.config import SourceConfig, require_path
from unified_net.data.sources.coco_keypoints import load_coco_keypoints
from unified_net.data.sources.common import DataError, DataNotFoundError, SampleList, source_name
from unified_net.data.sources.images import load_images
from unified_net.data.sources.packed import load_packed
from unified_net.data.sources.seg_masks import load_seg_masks
from unified_net.data.sources.synthetic import load_synthetic_source
from unified_net.data.sources.torso21 import load_torso21
from unified_net.data.sources.voc import load_voc
from unified_net.data.sources.yolo import load_yolo

__all__ = ["LOADERS", "DataError", "DataNotFoundError", "SampleList", "load_source", "source_name"]


LOADERS: dict[str, Callable[..., SampleList]] = {
    "coco_keypoints": load_coco_keypoints,
    "yolo": load_yolo,
    "voc": load_voc,
    "torso21": load_torso21,
    "seg_masks": load_seg_masks,
    "images": load_images,
    "synthetic": load_synthetic_source,
    "packed": load_packed,
}


def load_source(cfg: SourceConfig, progress: bool = True, max_bad_fraction: float = 0.05) -> SampleList:
    """Dispatch on cfg.kind; returns the samples (with `.skipped`, the bad files left out). A
    missing path or image folder is a DataNotFoundError naming the config key and file."""
    loader = LOADERS.get(cfg.kind)
    if loader is None:
        raise DataError(f"source {cfg.path}: unknown kind {cfg.kind!r}; known kinds: {', '.join(sorted(LOADERS))}")
    for field in cfg.path_fields():
        require_path(cfg, field, f"{cfg.kind} data" if field == "path" else "image folder", DataNotFoundError)
    return loader(cfg, progress=progress, max_bad_fraction=max_bad_fraction)
