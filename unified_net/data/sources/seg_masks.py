"""seg_masks: image + mask pairs -> segmentation samples.

Reads: cfg.path with image/ + target/, or input/ + output/ (at the top and in every
sub-folder), or options.image_dir + mask_dir; masks NAME.png pair with the image NAME.*
(a mask naming a missing image is a bad record, an image without a mask is left out).
A mask is colour (BGR per class, options.colors) or index (pixel value -> class,
options.index), decided per file under encoding auto; another resolution of the same
aspect ratio is resized (nearest).
Yields: labels["segmentation"]: core.labels.Mask (H, W) uint8 vocab.SEGMENTATION_CLASSES
indices, 255 where no class matches; no other labels. Groups: the mask's stem.
Options (SegMasksOptions): encoding, colors, index, image_dir, mask_dir.
"""

from __future__ import annotations

import logging
from pathlib import Path
from typing import Literal

import numpy as np
from pydantic import field_validator

from unified_net.core.config import SourceConfig
from unified_net.core.labels import Mask
from unified_net.core.vocab import SEG_IGNORE, SEGMENTATION_CLASSES
from unified_net.data.sources.common import DataError, Options, Record, SampleList, existing, fit_mask, images_in, mask_lut, materialise, parse_options, read_mask

log = logging.getLogger(__name__)


class SegMasksOptions(Options):
    encoding: Literal["auto", "bgr_colors", "index"] = "auto"  # auto: per file, colour vs index mask
    colors: dict[str, tuple[int, int, int]] = {"background": (0, 0, 0), "lines": (0, 128, 0), "field": (0, 128, 128)}
    # The ball (bonn_seg_extra index 1) stands on the field: field, as in bonn_seg's polygons.
    index: dict[int, str | None] = {0: "background", 1: "field", 2: "lines", 3: "field"}
    image_dir: str | None = None  # relative to path; None: image/+target/ or */input/+*/output/
    mask_dir: str | None = None

    @field_validator("colors")
    @classmethod
    def _known_colors(cls, v):
        for name in v:
            if name not in SEGMENTATION_CLASSES:
                raise ValueError(f"colors: {name!r} is not one of {SEGMENTATION_CLASSES}")
        return v

    @field_validator("index")
    @classmethod
    def _known_index(cls, v):
        for value, name in v.items():
            if name is not None and name not in SEGMENTATION_CLASSES:
                raise ValueError(f"index[{value}]: {name!r} is not one of {SEGMENTATION_CLASSES}")
        return v


def _seg_layouts(root: Path, opts: SegMasksOptions) -> list[tuple[Path, Path]]:
    """(image folder, mask folder) pairs of a seg_masks source."""
    if (opts.image_dir is None) != (opts.mask_dir is None):
        raise DataError(f"{root}: set both options.image_dir and options.mask_dir, or neither")
    if opts.image_dir is not None:
        return [(existing(root / opts.image_dir, "image folder", True), existing(root / opts.mask_dir, "mask folder", True))]
    if (root / "image").is_dir() and (root / "target").is_dir():
        return [(root / "image", root / "target")]
    pairs = [(d / "input", d / "output") for d in sorted(root.iterdir()) if (d / "input").is_dir() and (d / "output").is_dir()]
    if (root / "input").is_dir() and (root / "output").is_dir():
        pairs.insert(0, (root / "input", root / "output"))
    if not pairs:
        raise DataError(f"{root}: no image/+target/ or */input/+*/output/ folders; set options.image_dir and mask_dir")
    return pairs


def _decode_mask(mask: np.ndarray, opts: SegMasksOptions, where: Path) -> np.ndarray:
    """(H, W) or (H, W, 3) mask as read -> (H, W) uint8 class indices, 255 where unmatched."""
    encoding = opts.encoding
    if encoding == "auto":
        grey = mask.ndim == 2 or ((mask[..., 0] == mask[..., 1]).all() and (mask[..., 1] == mask[..., 2]).all())
        encoding = "index" if grey else "bgr_colors"
    if encoding == "index":
        return mask_lut(opts.index)[mask if mask.ndim == 2 else mask[..., 0]]
    if mask.ndim != 3 or mask.shape[2] < 3:
        raise DataError(f"{where}: encoding bgr_colors needs a 3-channel mask, got shape {mask.shape}")
    out = np.full(mask.shape[:2], SEG_IGNORE, dtype=np.uint8)
    for name, bgr in opts.colors.items():
        out[(mask[..., :3] == np.asarray(bgr, dtype=mask.dtype)).all(axis=2)] = SEGMENTATION_CLASSES.index(name)
    return out


def load_seg_masks(cfg: SourceConfig, progress: bool = True, max_bad_fraction: float = 0.05) -> SampleList:
    """Image + mask pairs (pairs found by mask file: a mask naming a missing image is bad,
    an image without mask is not part of the source) -> segmentation samples."""
    opts = parse_options(SegMasksOptions, cfg)
    root = existing(cfg.path, "segmentation data folder", want_dir=True)
    records = []
    for image_dir, mask_dir in _seg_layouts(root, opts):
        by_stem = {p.stem: p for p in images_in(image_dir)}
        masks = sorted(p for p in mask_dir.iterdir() if p.suffix.lower() == ".png")
        unpaired = sorted(set(by_stem) - {m.stem for m in masks})
        if unpaired:
            log.info("%s: %d images without a mask in %s are left out: %s", image_dir, len(unpaired), mask_dir, unpaired[:5])
        for mask_path in masks:
            image_path = by_stem.get(mask_path.stem, image_dir / (mask_path.stem + ".jpg"))

            def labels(image: np.ndarray, mask_path: Path = mask_path) -> dict:
                mask = read_mask(mask_path)
                return {"labels": {"segmentation": Mask(fit_mask(_decode_mask(mask, opts, mask_path), image, mask_path), SEGMENTATION_CLASSES, SEG_IGNORE)}}

            records.append(Record(image_path, image_path.relative_to(root).as_posix(), mask_path.stem, labels))
    if not records:
        raise DataError(f"{root}: no mask files (*.png) found")
    return materialise(records, cfg, progress, max_bad_fraction)
