"""yolo: YOLO/YOEO labels -> detection samples (plus segmentation where masks exist).

Reads: cfg.path, a list .txt of image paths (relative to options.root, default the list's
folder; YOEO's repository-relative entries fall back to images/ beside the list) or a folder
(its images/, else the folder itself searched recursively; cfg.images overrides). Labels:
`cls cx cy w h` (normalised) in labels/X.txt mirroring images/X.png, or X.txt beside the
image; class names from a .names/.txt or YAML file; masks NAME.png (class id in every
channel) in seg_dir, default yoeo_segmentations/ or segmentations/.
Yields: labels["boxes"]: core.labels.Boxes, xyxy pixels clipped to the image, classes through
class_map (names it does not mention as they are; null drops a class), labelled = every class
kept (an image without a label file is a negative for all of them, the YOLO convention);
labels["segmentation"]: a Mask via seg_map where a mask exists.
Groups: the sub-folder when images lie in sub-folders (group_by auto/folder), else the file.
Options (YoloOptions): names, class_map, root, seg_dir, seg_map, group_by.
"""

from __future__ import annotations

import logging
from collections.abc import Callable
from pathlib import Path
from typing import Literal

import numpy as np
import yaml
from pydantic import field_validator

from unified_net.core.config import SourceConfig
from unified_net.core.labels import Boxes, Mask
from unified_net.core.vocab import SEG_IGNORE, SEGMENTATION_CLASSES
from unified_net.data.sources.common import (
    DataError,
    Options,
    Record,
    SampleList,
    boxes_array,
    check_box,
    existing,
    fit_mask,
    images_in,
    mask_lut,
    materialise,
    parse_options,
    read_mask,
)
from unified_net.io.image_limits import IMAGE_SUFFIXES

log = logging.getLogger(__name__)


class YoloOptions(Options):
    names: str | None = None  # names file (.names/.txt lines or YAML); None: found beside the data
    class_map: dict[str, str | None] | None = None  # source class -> class name (null: drop); unmentioned names stay
    root: str | None = None  # folder that list-file entries are relative to (itself relative to the list's folder); None: the list's folder
    seg_dir: str | None = None  # masks NAME.png; None: yoeo_segmentations/ or segmentations/ if present
    seg_map: dict[int, str | None] = {0: "background", 1: "lines", 2: "field"}  # mask value -> class
    group_by: Literal["auto", "file", "folder"] = "auto"  # auto: folder when images lie in sub-folders

    @field_validator("seg_map")
    @classmethod
    def _known_seg(cls, v):
        for value, name in v.items():
            if name is not None and name not in SEGMENTATION_CLASSES:
                raise ValueError(f"seg_map[{value}]: {name!r} is not one of {SEGMENTATION_CLASSES}")
        return v


def _read_names(path: Path) -> list[str]:
    text = path.read_text()
    if path.suffix.lower() not in (".yaml", ".yml"):
        return [line.strip() for line in text.splitlines() if line.strip()]
    try:
        tree = yaml.safe_load(text)
    except yaml.YAMLError as err:
        raise DataError(f"{path}: not valid YAML ({err})") from None
    if isinstance(tree, dict):
        tree = tree.get("names", tree.get("detection"))
    if isinstance(tree, dict):
        tree = [tree[k] for k in sorted(tree)]
    if not isinstance(tree, list) or not all(isinstance(n, str) for n in tree):
        raise DataError(f"{path}: expected a list of class names (top level, 'names' or 'detection')")
    return tree


def _find_names(root: Path) -> Path:
    found = sorted(root.glob("*.names")) + sorted(p for p in root.glob("*.y*ml") if "name" in p.stem or p.stem == "data")
    if len(found) != 1:
        raise DataError(f"{root}: found {len(found)} class-name files ({[p.name for p in found]}); set options.names")
    return found[0]


def _label_path(image: Path) -> Path | None:
    parts = list(image.parts)
    if "images" in parts:
        i = len(parts) - 1 - parts[::-1].index("images")
        candidate = Path(*parts[:i], "labels", *parts[i + 1 :]).with_suffix(".txt")
        if candidate.is_file():
            return candidate
    beside = image.with_suffix(".txt")
    return beside if beside.is_file() else None


def _resolve_listed(entry: str, root: Path, list_dir: Path) -> Path:
    """A list-file entry -> image path. YOEO lists paths relative to its repository root
    (data/custom/images/X.png): fall back to images/ beside the list file."""
    raw = Path(entry)
    for candidate in (raw if raw.is_absolute() else root / raw, list_dir / "images" / raw.name, list_dir / raw.name):
        if candidate.is_file():
            return candidate
    return root / raw


def _read_yolo_boxes(path: Path, names: list[str], h: int, w: int) -> tuple[list[list[float]], list[str]]:
    boxes, classes = [], []
    for n, line in enumerate(path.read_text().splitlines(), 1):
        if not line.strip():
            continue
        fields = line.split()
        try:
            cls_id, cx, cy, bw, bh = int(fields[0]), *map(float, fields[1:5])
        except (ValueError, IndexError):
            raise DataError(f"{path}:{n}: expected 'class cx cy w h', got {line.strip()!r}") from None
        if not 0 <= cls_id < len(names):
            raise DataError(f"{path}:{n}: class id {cls_id} outside the {len(names)} names")
        x1, y1 = (cx - bw / 2) * w, (cy - bh / 2) * h
        boxes.append(check_box([x1, y1, x1 + bw * w, y1 + bh * h], h, w, f"{path}:{n}"))
        classes.append(names[cls_id])
    return boxes, classes


def list_file_inputs(cfg: SourceConfig) -> list[Path]:
    """A list .txt's inputs beyond cfg.path: the folders of the images it lists and of their
    label files, and its names file ([] for a folder source, whose folder holds them all)."""
    path = Path(cfg.path)
    if not path.is_file():
        return []
    opts = parse_options(YoloOptions, cfg)
    root = path.parent / opts.root if opts.root else path.parent
    images = [_resolve_listed(e.strip(), root, path.parent) for e in path.read_text(errors="replace").splitlines() if e.strip()]
    labels = [label for label in map(_label_path, images) if label is not None]
    names = [path.parent / opts.names] if opts.names else []
    return sorted({p.parent for p in images + labels}) + names


def load_yolo(cfg: SourceConfig, progress: bool = True, max_bad_fraction: float = 0.05) -> SampleList:
    """YOLO/YOEO `cls cx cy w h` (normalised) labels, listed by a txt of image paths or found
    in a folder -> detection samples (plus segmentation where masks exist). An image without
    a label file is a negative for every mapped class (the YOLO convention)."""
    opts = parse_options(YoloOptions, cfg)
    path = existing(cfg.path, "YOLO data (a folder or a list .txt)")
    if path.is_file():
        root = path.parent / opts.root if opts.root else path.parent  # an absolute root is kept
        data_dir = path.parent
        images = [_resolve_listed(e.strip(), root, data_dir) for e in path.read_text().splitlines() if e.strip()]
        if not images:
            raise DataError(f"{path}: the list file names no images")
    else:
        data_dir = root = path
        folder = Path(cfg.images) if cfg.images else (path / "images" if (path / "images").is_dir() else path)
        images = images_in(existing(folder, "image folder", want_dir=True), recursive=folder == path)
        if not images:
            raise DataError(f"{folder}: no images ({', '.join(IMAGE_SUFFIXES)})")

    names_path = existing(data_dir / opts.names, "names file") if opts.names else _find_names(data_dir)
    names = _read_names(names_path)
    class_map = {n: n for n in names} | (opts.class_map or {})
    unknown = [k for k in class_map if k not in names]
    if unknown:
        raise DataError(f"options.class_map names {unknown}, not in {names_path} ({names})")
    labelled = frozenset(v for v in class_map.values() if v)

    if opts.seg_dir:
        seg_dir = existing(data_dir / opts.seg_dir, "segmentation folder", want_dir=True)
    else:
        seg_dir = next((data_dir / d for d in ("yoeo_segmentations", "segmentations") if (data_dir / d).is_dir()), None)
    lut = mask_lut(opts.seg_map)

    def labels_for(image_path: Path) -> Callable[[np.ndarray], dict]:
        def labels(image: np.ndarray) -> dict:
            h, w = image.shape[:2]
            label_path = _label_path(image_path)
            boxes, classes = _read_yolo_boxes(label_path, names, h, w) if label_path else ([], [])
            keep = [i for i, c in enumerate(classes) if class_map.get(c)]
            found = {"boxes": Boxes(boxes_array([boxes[i] for i in keep]), [class_map[classes[i]] for i in keep], labelled)}
            mask_path = seg_dir / (image_path.stem + ".png") if seg_dir else None
            if mask_path is not None and mask_path.is_file():
                mask = read_mask(mask_path)
                # YOEO masks carry the class id in every channel.
                found["segmentation"] = Mask(lut[fit_mask(mask if mask.ndim == 2 else mask[..., 0], image, mask_path)], SEGMENTATION_CLASSES, SEG_IGNORE)
            return {"labels": found}

        return labels

    def group_of(image_path: Path) -> str:
        try:
            rel = image_path.parent.relative_to(root)
        except ValueError:
            rel = Path()
        in_subfolder = rel.parts and rel.parts[-1] != "images"
        folder = opts.group_by == "folder" or (opts.group_by == "auto" and in_subfolder)
        return rel.as_posix() if folder else image_path.stem

    records = [Record(p, p.relative_to(root).as_posix() if p.is_relative_to(root) else p.name, group_of(p), labels_for(p)) for p in images]
    return materialise(records, cfg, progress, max_bad_fraction)
