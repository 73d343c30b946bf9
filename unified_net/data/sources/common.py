"""Pieces every source loader shares: errors, the record -> Sample pipeline, box and mask checks.

A loader lists `Record`s (image path, image id, group, a function image -> label fields)
without decoding; `materialise` then applies cfg.split (by group, never cutting one) and
cfg.limit, decodes each image once (cv2, (H, W, 3) uint8 BGR), skips and counts bad files
(more than max_bad_fraction of them: DataError) and returns a `SampleList`.
Each loader's options are a pydantic model derived from `Options` (unknown keys rejected),
read from cfg.options by `parse_options`.
Also: box checks (`check_box`, `check_class`, `boxes_array`), sequential-frame groups
(`block_groups`) and mask reading (`read_mask`, `fit_mask`, `mask_lut`), used by several kinds.
"""

from __future__ import annotations

import logging
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import cv2
import numpy as np
from pydantic import BaseModel, ConfigDict, ValidationError
from tqdm import tqdm

from unified_net.core.config import SourceConfig, validation_lines
from unified_net.core.sample import Sample
from unified_net.core.vocab import DETECTION_CLASSES, SEG_IGNORE, SEGMENTATION_CLASSES
from unified_net.data.sampling import split_by_group
from unified_net.io.image_limits import IMAGE_SUFFIXES, ImageTooLarge, read_image

log = logging.getLogger(__name__)


class DataError(ValueError):
    """Input data that cannot be used; the message names the file and the problem."""


class DataNotFoundError(DataError, FileNotFoundError):
    """A file or folder named by a config or an annotation does not exist."""


class SampleList(list):
    """The samples of one source plus `skipped`: one 'FILE: problem' line per bad image."""

    def __init__(self, samples: list[Sample], skipped: list[str]):
        super().__init__(samples)
        self.skipped = skipped


@dataclass
class Record:
    """One image before decoding. `labels(image)` returns the Sample fields of its labels
    (it may raise DataError, which counts the image as bad)."""

    image_path: Path
    image_id: str
    group: str
    labels: Callable[[np.ndarray], dict]


class Options(BaseModel):
    model_config = ConfigDict(extra="forbid")


def parse_options(model: type[Options], cfg: SourceConfig) -> Options:
    try:
        return model.model_validate(cfg.options)
    except ValidationError as err:
        lines = validation_lines(err, "options.", unknown="unknown option", strip_value_error=False)
        raise DataError("\n  ".join([f"source {cfg.kind}:{cfg.path}: invalid options"] + lines)) from None


def source_name(cfg: SourceConfig) -> str:
    return cfg.name or Path(cfg.path).stem


def existing(path: str | Path, what: str, want_dir: bool | None = None) -> Path:
    path = Path(path)
    if not path.exists():
        raise DataNotFoundError(f"{path}: {what} not found")
    if want_dir is True and not path.is_dir():
        raise DataError(f"{path}: expected a folder ({what})")
    if want_dir is False and not path.is_file():
        raise DataError(f"{path}: expected a file ({what})")
    return path


def images_in(folder: Path, recursive: bool = False) -> list[Path]:
    pattern = folder.rglob("*") if recursive else folder.iterdir()
    return sorted(p for p in pattern if p.is_file() and p.suffix.lower() in IMAGE_SUFFIXES)


def select(items: list, cfg: SourceConfig) -> list:
    """Apply cfg.split (by group, never cutting one) and cfg.limit to records or samples."""
    if cfg.split != "all":
        val = split_by_group((it.group for it in items), cfg.val_fraction, cfg.split_seed)
        items = [it for it in items if (it.group in val) == (cfg.split == "val")]
    if cfg.limit is not None:
        items = items[: cfg.limit]
    return items


def _check_bad(name: str, total: int, bad: list[str], max_bad_fraction: float) -> None:
    if not bad:
        return
    listed = "\n  ".join(bad[:10]) + (f"\n  ... and {len(bad) - 10} more" if len(bad) > 10 else "")
    if len(bad) > max_bad_fraction * total:
        raise DataError(
            f"source {name}: {len(bad)} of {total} samples are bad "
            f"(more than max_bad_fraction={max_bad_fraction}):\n  {listed}"
        )
    log.warning("source %s: skipped %d of %d samples:\n  %s", name, len(bad), total, listed)


def materialise(records: list[Record], cfg: SourceConfig, progress: bool, max_bad_fraction: float) -> SampleList:
    name = source_name(cfg)
    records = select(records, cfg)
    if not records:
        raise DataError(f"source {name} ({cfg.path}): no samples (split={cfg.split}, limit={cfg.limit})")
    samples, bad = [], []
    for rec in tqdm(records, desc=f"loading {name}", unit="img", disable=None if progress else True):
        if not rec.image_path.is_file():
            bad.append(f"{rec.image_path}: image file not found")
            continue
        try:
            image = read_image(rec.image_path)
        except ImageTooLarge as err:
            bad.append(f"{rec.image_path}: {err}")
            continue
        if image is None:
            bad.append(f"{rec.image_path}: not a decodable image")
            continue
        try:
            fields = rec.labels(image)
        except DataError as err:
            bad.append(str(err))
            continue
        samples.append(Sample(image=image, source=name, image_id=rec.image_id, group=rec.group, **fields))
    _check_bad(name, len(records), bad, max_bad_fraction)
    return SampleList(samples, bad)


def block_groups(names: list[str], block: int, prefix: str = "block") -> dict[str, str]:
    """Sequential frames without a sequence id: contiguous blocks of `block` by sorted name,
    so near-duplicate neighbours stay on one side of a split."""
    return {n: f"{prefix}{i // block:04d}" for i, n in enumerate(sorted(names))}


def check_class(name: str, where: str) -> str:
    if name not in DETECTION_CLASSES:
        raise ValueError(f"{where}: {name!r} is not a detection class ({', '.join(DETECTION_CLASSES)})")
    return name


def boxes_array(boxes: list[list[float]]) -> np.ndarray:
    return np.asarray(boxes, dtype=np.float32).reshape(-1, 4)


def check_box(box: list[float], h: int, w: int, where: str) -> list[float]:
    """xyxy box -> the box clipped to the image; DataError (a bad record, not a negative) when
    it is not finite, inverted or empty, lies wholly outside the image, or reaches more than
    one image width or height beyond it (1e308: a broken label, not an object at the edge)."""
    if not np.isfinite(box).all():
        raise DataError(f"{where}: box {box} is not finite")
    x1, y1, x2, y2 = box
    if not (x2 > x1 and y2 > y1):
        raise DataError(f"{where}: box {box} is inverted or empty (needs xmax > xmin, ymax > ymin)")
    clipped = [max(0.0, x1), max(0.0, y1), min(float(w), x2), min(float(h), y2)]
    if not (clipped[2] > clipped[0] and clipped[3] > clipped[1]):
        raise DataError(f"{where}: box {box} lies outside the {w}x{h} image")
    if min(x1, x2) < -w or max(x1, x2) > 2 * w or min(y1, y2) < -h or max(y1, y2) > 2 * h:
        raise DataError(f"{where}: box {box} reaches more than the image's own size beyond the {w}x{h} image")
    return clipped


def mask_lut(mapping: dict[int, str | None]) -> np.ndarray:
    lut = np.full(256, SEG_IGNORE, dtype=np.uint8)
    for value, name in mapping.items():
        if name is not None:
            lut[int(value)] = SEGMENTATION_CLASSES.index(name)
    return lut


def read_mask(path: Path) -> np.ndarray:
    """Mask file -> array as stored; DataError when it is undecodable or above the pixel limit."""
    try:
        mask = read_image(path, cv2.IMREAD_UNCHANGED)
    except ImageTooLarge as err:
        raise DataError(f"{path}: {err}") from None
    if mask is None:
        raise DataError(f"{path}: not a decodable mask")
    return mask


MASK_ASPECT_TOLERANCE = 0.1  # a mask may be stored at another resolution, not at another shape


def fit_mask(mask: np.ndarray, image: np.ndarray, where: Path) -> np.ndarray:
    """Mask -> the image's size (nearest neighbour); DataError when its aspect ratio differs by
    more than MASK_ASPECT_TOLERANCE or it is under 1/8 of the image on a side: stretched, such
    a mask would label the wrong pixels."""
    h, w = image.shape[:2]
    mh, mw = mask.shape[:2]
    if (mh, mw) != (h, w):
        if abs((mw / mh) / (w / h) - 1) > MASK_ASPECT_TOLERANCE or mh * 8 < h or mw * 8 < w:
            raise DataError(f"{where}: mask is {mw}x{mh}, the image {w}x{h}: not the same picture")
        mask = cv2.resize(mask, (w, h), interpolation=cv2.INTER_NEAREST)
    return mask
