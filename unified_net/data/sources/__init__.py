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
from pathlib import Path

from unified_net.core.config import SourceConfig, require_path
from unified_net.data.sources.coco_keypoints import load_coco_keypoints
from unified_net.data.sources.common import DataError, DataNotFoundError, SampleList, source_name
from unified_net.data.sources.images import load_images
from unified_net.data.sources.packed import load_packed
from unified_net.data.sources.seg_masks import load_seg_masks
from unified_net.data.sources.synthetic import load_synthetic_source
from unified_net.data.sources.torso21 import load_torso21
from unified_net.data.sources.voc import load_voc
from unified_net.data.sources.yolo import list_file_inputs, load_yolo

__all__ = ["LOADERS", "DataError", "DataNotFoundError", "SampleList", "load_source", "source_inputs", "source_name", "spec_inputs"]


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


# Kinds whose files are not all under cfg.path and cfg.images (SourceConfig.input_paths).
MORE_INPUTS: dict[str, Callable[[SourceConfig], list[Path]]] = {"yolo": list_file_inputs}


def source_inputs(cfg: SourceConfig) -> list[Path]:
    """The files and folders a source is read from, which no output may be or replace."""
    more = MORE_INPUTS.get(cfg.kind)
    try:
        return cfg.input_paths() + (more(cfg) if more else [])
    except (OSError, ValueError):  # an unreadable list or bad options: the loader names the problem
        return cfg.input_paths()


def spec_inputs(specs: list[str]) -> list[Path]:
    """The inputs of data given as KIND:PATH specs or as plain paths (an image folder, a log)."""
    return [p for spec in specs for p in ([Path(spec)] if Path(spec).exists() or ":" not in spec else source_inputs(SourceConfig.parse_spec(spec)))]


def load_source(cfg: SourceConfig, progress: bool = True, max_bad_fraction: float = 0.05) -> SampleList:
    """Dispatch on cfg.kind; returns the samples (with `.skipped`, the bad files left out). A
    missing path or image folder is a DataNotFoundError naming the config key and file."""
    loader = LOADERS.get(cfg.kind)
    if loader is None:
        raise DataError(f"source {cfg.path}: unknown kind {cfg.kind!r}; known kinds: {', '.join(sorted(LOADERS))}")
    for field in cfg.path_fields():
        require_path(cfg, field, f"{cfg.kind} data" if field == "path" else "image folder", DataNotFoundError)
    return loader(cfg, progress=progress, max_bad_fraction=max_bad_fraction)
