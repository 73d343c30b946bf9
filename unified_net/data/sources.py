"""Dataset sources: a `SourceConfig` -> a list of `Sample`s with decoded images and labels.

In: SourceConfig (kind, path, images, split, val_fraction, split_seed, limit, options).
Out: Samples with image (H, W, 3) uint8 BGR decoded once by cv2.imread; boxes (N, 4)
float32 xyxy pixels; keypoints (R, 6, 3) float32 x, y, v in vocab.KEYPOINT_NAMES order;
seg (H, W) uint8 vocab.SEGMENTATION_CLASSES indices (255 ignore); valid (H, W) uint8;
meta["box_attrs"]: optional per-box lists (name -> one value per box) that augmentation
filters together with the boxes.
A task a source does not label stays None (unlabelled), never "absent".

Every loader lists records (image path, group, a function image -> labels) without
decoding; `_materialise` then applies split and limit, decodes, skips and counts bad files.
"""

from __future__ import annotations

import json
import logging
import re
import warnings
import xml.etree.ElementTree as ET
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Literal

import cv2
import numpy as np
import yaml
from pydantic import BaseModel, ConfigDict, ValidationError, field_validator
from tqdm import tqdm

from unified_net.core.config import SourceConfig, validation_lines
from unified_net.data.sample import Sample
from unified_net.io.image_limits import IMAGE_SUFFIXES, ImageTooLarge, read_image
from unified_net.data.sampling import split_by_group
from unified_net.core.vocab import DETECTION_CLASSES, KEYPOINT_NAMES, SEG_IGNORE, SEGMENTATION_CLASSES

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
class _Record:
    """One image before decoding. `labels(image)` returns the Sample fields of its labels
    (it may raise DataError, which counts the image as bad)."""

    image_path: Path
    image_id: str
    group: str
    labels: Callable[[np.ndarray], dict]


class _Options(BaseModel):
    model_config = ConfigDict(extra="forbid")


def _options(model: type[_Options], cfg: SourceConfig) -> _Options:
    try:
        return model.model_validate(cfg.options)
    except ValidationError as err:
        lines = validation_lines(err, "options.", unknown="unknown option", strip_value_error=False)
        raise DataError("\n  ".join([f"source {cfg.kind}:{cfg.path}: invalid options"] + lines)) from None


def source_name(cfg: SourceConfig) -> str:
    return cfg.name or Path(cfg.path).stem


def _existing(path: str | Path, what: str, want_dir: bool | None = None) -> Path:
    path = Path(path)
    if not path.exists():
        raise DataNotFoundError(f"{path}: {what} not found")
    if want_dir is True and not path.is_dir():
        raise DataError(f"{path}: expected a folder ({what})")
    if want_dir is False and not path.is_file():
        raise DataError(f"{path}: expected a file ({what})")
    return path


def _images_in(folder: Path, recursive: bool = False) -> list[Path]:
    pattern = folder.rglob("*") if recursive else folder.iterdir()
    return sorted(p for p in pattern if p.is_file() and p.suffix.lower() in IMAGE_SUFFIXES)


def _select(items: list, cfg: SourceConfig) -> list:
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


def _materialise(records: list[_Record], cfg: SourceConfig, progress: bool, max_bad_fraction: float) -> SampleList:
    name = source_name(cfg)
    records = _select(records, cfg)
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


def _block_groups(names: list[str], block: int, prefix: str = "block") -> dict[str, str]:
    """Sequential frames without a sequence id: contiguous blocks of `block` by sorted name,
    so near-duplicate neighbours stay on one side of a split."""
    return {n: f"{prefix}{i // block:04d}" for i, n in enumerate(sorted(names))}


def _check_class(name: str, where: str) -> str:
    if name not in DETECTION_CLASSES:
        raise ValueError(f"{where}: {name!r} is not a detection class ({', '.join(DETECTION_CLASSES)})")
    return name


def _boxes_array(boxes: list[list[float]]) -> np.ndarray:
    return np.asarray(boxes, dtype=np.float32).reshape(-1, 4)


def _check_box(box: list[float], h: int, w: int, where: str) -> list[float]:
    """xyxy box -> the box clipped to the image; DataError (a bad record, not a negative) when
    it is not finite, inverted or empty, or lies wholly outside the image."""
    if not np.isfinite(box).all():
        raise DataError(f"{where}: box {box} is not finite")
    x1, y1, x2, y2 = box
    if not (x2 > x1 and y2 > y1):
        raise DataError(f"{where}: box {box} is inverted or empty (needs xmax > xmin, ymax > ymin)")
    clipped = [max(0.0, x1), max(0.0, y1), min(float(w), x2), min(float(h), y2)]
    if not (clipped[2] > clipped[0] and clipped[3] > clipped[1]):
        raise DataError(f"{where}: box {box} lies outside the {w}x{h} image")
    return clipped


# ---------------------------------------------------------------------------------------
# coco_keypoints


class CocoKeypointsOptions(_Options):
    keypoint_names: list[str] | None = None  # the file's keypoints in order; None: the category's list
    rename: dict[str, str] = {}  # file keypoint name -> vocab.KEYPOINT_NAMES name
    category: str | None = None  # None: every category that has keypoints
    ungrouped_block: int = 25  # images without youtube_url: groups of this many sorted names
    # Also label robot detections: each pose's keypoint span as a "robot" box (anchor = bottom
    # centre, between the feet), in images where every pose shows its head and a foot (elsewhere
    # the span would put the anchor at a knee or a shoulder, so such images stay unlabelled).
    robot_boxes: bool = False


def _crowd_mask(segmentation, h: int, w: int, where: str) -> np.ndarray:
    """COCO crowd segmentation (compressed/uncompressed RLE or polygons) -> (h, w) uint8 0/1."""
    from pycocotools import mask as mask_utils

    from unified_net.evaluation.coco_pose import coco_rle

    try:
        compressed = not isinstance(segmentation, list) and not isinstance(segmentation.get("counts"), list)
        if compressed and list(segmentation["size"]) != [h, w]:
            raise DataError(f"{where}: crowd RLE size {segmentation['size']} differs from the image {h}x{w} (h x w)")
        rle = coco_rle(segmentation, h, w)
        with warnings.catch_warnings():  # pycocotools' numpy-2 copy= deprecation, not ours
            warnings.simplefilter("ignore", DeprecationWarning)
            return mask_utils.decode(rle).astype(np.uint8)
    except (KeyError, TypeError, ValueError, AttributeError) as err:
        if isinstance(err, DataError):
            raise
        raise DataError(f"{where}: unreadable or missing crowd segmentation ({type(err).__name__}: {err})") from None


def _keypoint_order(file_names: list[str], rename: dict[str, str], where: str) -> list[int]:
    """Index into the file's keypoints for each vocab keypoint."""
    mapped = [rename.get(n, n) for n in file_names]
    missing = [n for n in KEYPOINT_NAMES if n not in mapped]
    if missing:
        raise DataError(
            f"{where}: keypoints {missing} not found in the file's names {file_names} "
            f"(map them with options.rename onto {list(KEYPOINT_NAMES)})"
        )
    return [mapped.index(n) for n in KEYPOINT_NAMES]


def load_coco_keypoints(cfg: SourceConfig, progress: bool = True, max_bad_fraction: float = 0.05) -> SampleList:
    """COCO keypoint JSON (HumanoidRobotPose quirks handled) -> pose samples.

    boxes: the keypoint span of each pose (the stored bbox is [x, y, h, w] in HRP and is
    ignored) with class "robot"; det_labelled stays None, so they are no detection labels,
    unless options.robot_boxes labels the class robot.
    Crowd regions (iscrowd RLE: robots nobody labelled) become valid=0 pixels.
    """
    opts = _options(CocoKeypointsOptions, cfg)
    ann_path = _existing(cfg.path, "COCO keypoint JSON", want_dir=False)
    image_dir = _existing(cfg.images or ann_path.parent / "images", "image folder", want_dir=True)
    try:
        data = json.loads(ann_path.read_text())
        images, annotations, categories = data["images"], data["annotations"], data.get("categories", [])
    except json.JSONDecodeError as err:
        raise DataError(f"{ann_path}: not valid JSON ({err})") from None
    except (KeyError, TypeError):
        raise DataError(f"{ann_path}: a COCO file needs 'images' and 'annotations' lists") from None
    if not images:
        raise DataError(f"{ann_path}: the annotation file lists no images")
    for i, im in enumerate(images):
        if not isinstance(im, dict) or "id" not in im or not isinstance(im.get("file_name"), str):
            raise DataError(f"{ann_path}: images[{i}] needs an 'id' and a 'file_name' (a COCO image entry)")
    for i, ann in enumerate(annotations):
        if not isinstance(ann, dict):
            raise DataError(f"{ann_path}: annotations[{i}] is not an object")

    cats = [c for c in categories if opts.category is None or c.get("name") == opts.category]
    if opts.category is not None and not cats:
        raise DataError(f"{ann_path}: no category named {opts.category!r}")
    cat_ids = {c["id"] for c in cats if "keypoints" in c or opts.keypoint_names}
    file_names = opts.keypoint_names or next((c["keypoints"] for c in cats if "keypoints" in c), list(KEYPOINT_NAMES))
    order = _keypoint_order(file_names, opts.rename, str(ann_path))

    by_image: dict[int, list[dict]] = {}
    for ann in annotations:
        if not cats or ann.get("category_id") in cat_ids:
            by_image.setdefault(ann.get("image_id"), []).append(ann)
    known = {im["id"] for im in images}
    orphans = sum(len(v) for k, v in by_image.items() if k not in known)
    if orphans:
        log.warning("%s: %d annotations name an image id that is not listed; ignored", ann_path, orphans)

    no_video = _block_groups([im["file_name"] for im in images if not im.get("youtube_url")], opts.ungrouped_block, "frames")

    def labels_for(image_info: dict, anns: list[dict]) -> Callable[[np.ndarray], dict]:
        def labels(image: np.ndarray) -> dict:
            h, w = image.shape[:2]
            where = f"{ann_path} image {image_info['file_name']}"
            if (image_info.get("height", h), image_info.get("width", w)) != (h, w):
                raise DataError(f"{where}: the JSON says {image_info.get('width')}x{image_info.get('height')}, the file is {w}x{h}")
            poses, crowd = [], np.zeros((h, w), dtype=np.uint8)
            for ann in anns:
                if ann.get("iscrowd"):
                    crowd |= _crowd_mask(ann.get("segmentation"), h, w, where)
                    continue
                try:
                    kps = np.asarray(ann.get("keypoints", []), dtype=np.float32)
                except (ValueError, TypeError):
                    raise DataError(f"{where}: annotation {ann.get('id')}: keypoints are not a flat list of numbers") from None
                if kps.size != 3 * len(file_names):
                    raise DataError(f"{where}: annotation {ann.get('id')} has {kps.size // 3} keypoints, expected {len(file_names)}")
                kps = kps.reshape(-1, 3)[order]
                if not np.isfinite(kps).all():
                    raise DataError(f"{where}: annotation {ann.get('id')} has non-finite keypoint values")
                outside = (kps[:, 2] > 0) & ((kps[:, 0] < 0) | (kps[:, 1] < 0) | (kps[:, 0] > w) | (kps[:, 1] > h))
                if outside.any():
                    log.warning("%s: annotation %s has keypoints outside the image; marked unlabelled", where, ann.get("id"))
                    kps[outside, 2] = 0
                if (kps[:, 2] > 0).any():
                    poses.append(kps)
            keypoints = np.stack(poses).astype(np.float32) if poses else np.zeros((0, len(KEYPOINT_NAMES), 3), np.float32)
            spans = [[*p[p[:, 2] > 0, :2].min(axis=0), *p[p[:, 2] > 0, :2].max(axis=0)] for p in keypoints]
            head, feet = KEYPOINT_NAMES.index("head"), [KEYPOINT_NAMES.index("left_foot"), KEYPOINT_NAMES.index("right_foot")]
            whole = all(p[head, 2] > 0 and (p[feet, 2] > 0).any() for p in keypoints)
            return {
                "det_labelled": frozenset({"robot"}) if opts.robot_boxes and whole else None,
                "keypoints": keypoints,
                "boxes": _boxes_array(spans),
                "box_classes": ["robot"] * len(spans),
                "valid": (1 - crowd) if crowd.any() else None,
                "meta": {"coco_id": image_info["id"], "crowd": sum(bool(a.get("iscrowd")) for a in anns)},
            }

        return labels

    records = []
    for im in sorted(images, key=lambda im: im["file_name"]):
        url = im.get("youtube_url")
        group = url.split("?")[0] if url else no_video[im["file_name"]]
        records.append(_Record(image_dir / im["file_name"], im["file_name"], group, labels_for(im, by_image.get(im["id"], []))))
    return _materialise(records, cfg, progress, max_bad_fraction)


# ---------------------------------------------------------------------------------------
# yolo


class YoloOptions(_Options):
    names: str | None = None  # names file (.names/.txt lines or YAML); None: found beside the data
    class_map: dict[str, str | None] | None = None  # source class -> detection class; None: same names
    root: str | None = None  # folder that list-file entries are relative to; None: the list's folder
    seg_dir: str | None = None  # masks NAME.png; None: yoeo_segmentations/ or segmentations/ if present
    seg_map: dict[int, str | None] = {0: "background", 1: "lines", 2: "field"}  # mask value -> class
    group_by: Literal["auto", "file", "folder"] = "auto"  # auto: folder when images lie in sub-folders

    @field_validator("class_map")
    @classmethod
    def _known_classes(cls, v):
        for src, dst in (v or {}).items():
            if dst is not None:
                _check_class(dst, f"class_map[{src!r}]")
        return v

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
        boxes.append(_check_box([x1, y1, x1 + bw * w, y1 + bh * h], h, w, f"{path}:{n}"))
        classes.append(names[cls_id])
    return boxes, classes


def _lut(mapping: dict[int, str | None]) -> np.ndarray:
    lut = np.full(256, SEG_IGNORE, dtype=np.uint8)
    for value, name in mapping.items():
        if name is not None:
            lut[int(value)] = SEGMENTATION_CLASSES.index(name)
    return lut


def _read_mask(path: Path) -> np.ndarray:
    """Mask file -> array as stored; DataError when it is undecodable or above the pixel limit."""
    try:
        mask = read_image(path, cv2.IMREAD_UNCHANGED)
    except ImageTooLarge as err:
        raise DataError(f"{path}: {err}") from None
    if mask is None:
        raise DataError(f"{path}: not a decodable mask")
    return mask


MASK_ASPECT_TOLERANCE = 0.1  # a mask may be stored at another resolution, not at another shape


def _fit_mask(mask: np.ndarray, image: np.ndarray, where: Path) -> np.ndarray:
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


def load_yolo(cfg: SourceConfig, progress: bool = True, max_bad_fraction: float = 0.05) -> SampleList:
    """YOLO/YOEO `cls cx cy w h` (normalised) labels, listed by a txt of image paths or found
    in a folder -> detection samples (plus segmentation where masks exist). An image without
    a label file is a negative for every mapped class (the YOLO convention)."""
    opts = _options(YoloOptions, cfg)
    path = _existing(cfg.path, "YOLO data (a folder or a list .txt)")
    if path.is_file():
        root = Path(opts.root) if opts.root else path.parent
        data_dir = path.parent
        images = [_resolve_listed(e.strip(), root, data_dir) for e in path.read_text().splitlines() if e.strip()]
        if not images:
            raise DataError(f"{path}: the list file names no images")
    else:
        data_dir = root = path
        folder = Path(cfg.images) if cfg.images else (path / "images" if (path / "images").is_dir() else path)
        images = _images_in(_existing(folder, "image folder", want_dir=True), recursive=folder == path)
        if not images:
            raise DataError(f"{folder}: no images ({', '.join(IMAGE_SUFFIXES)})")

    names_path = _existing(data_dir / opts.names, "names file") if opts.names else _find_names(data_dir)
    names = _read_names(names_path)
    class_map = opts.class_map if opts.class_map is not None else {n: n for n in names if n in DETECTION_CLASSES}
    unknown = [k for k in class_map if k not in names]
    if unknown:
        raise DataError(f"options.class_map names {unknown}, not in {names_path} ({names})")
    labelled = frozenset(v for v in class_map.values() if v)

    if opts.seg_dir:
        seg_dir = _existing(data_dir / opts.seg_dir, "segmentation folder", want_dir=True)
    else:
        seg_dir = next((data_dir / d for d in ("yoeo_segmentations", "segmentations") if (data_dir / d).is_dir()), None)
    lut = _lut(opts.seg_map)

    def labels_for(image_path: Path) -> Callable[[np.ndarray], dict]:
        def labels(image: np.ndarray) -> dict:
            h, w = image.shape[:2]
            label_path = _label_path(image_path)
            boxes, classes = _read_yolo_boxes(label_path, names, h, w) if label_path else ([], [])
            keep = [i for i, c in enumerate(classes) if class_map.get(c)]
            fields = {
                "boxes": _boxes_array([boxes[i] for i in keep]),
                "box_classes": [class_map[classes[i]] for i in keep],
                "det_labelled": labelled,
            }
            mask_path = seg_dir / (image_path.stem + ".png") if seg_dir else None
            if mask_path is not None and mask_path.is_file():
                mask = _read_mask(mask_path)
                # YOEO masks carry the class id in every channel.
                fields["seg"] = lut[_fit_mask(mask if mask.ndim == 2 else mask[..., 0], image, mask_path)]
            return fields

        return labels

    def group_of(image_path: Path) -> str:
        try:
            rel = image_path.parent.relative_to(root)
        except ValueError:
            rel = Path()
        in_subfolder = rel.parts and rel.parts[-1] != "images"
        folder = opts.group_by == "folder" or (opts.group_by == "auto" and in_subfolder)
        return rel.as_posix() if folder else image_path.stem

    records = [_Record(p, p.relative_to(root).as_posix() if p.is_relative_to(root) else p.name, group_of(p), labels_for(p)) for p in images]
    return _materialise(records, cfg, progress, max_bad_fraction)


# ---------------------------------------------------------------------------------------
# voc


class VocOptions(_Options):
    # An image without an XML: negative for all labelled classes, negative for the ball only,
    # or not a sample at all.
    missing_xml: Literal["negative_all", "negative_ball", "skip"] = "skip"
    labelled_classes: list[str] | None = None  # None: every class that occurs in the source's XMLs
    class_map: dict[str, str | None] = {}  # XML object name -> detection class (names in the vocab map to themselves)
    group_by: Literal["auto", "imageset", "block", "file"] = "auto"  # auto: imageset_NNN if named so, else block
    block_size: int = 25

    @field_validator("labelled_classes")
    @classmethod
    def _known_labelled(cls, v):
        for name in v or []:
            _check_class(name, "labelled_classes")
        return v

    @field_validator("class_map")
    @classmethod
    def _known_mapped(cls, v):
        for src, dst in v.items():
            if dst is not None:
                _check_class(dst, f"class_map[{src!r}]")
        return v


def _read_voc(path: Path, class_map: dict[str, str | None]) -> tuple[list[list[float]], list[str], set[str]]:
    """VOC XML -> (boxes xyxy, mapped classes, unmapped names)."""
    try:
        root = ET.parse(path).getroot()
        boxes, classes, unmapped = [], [], set()
        for obj in root.iter("object"):
            name = (obj.findtext("name") or "").strip()
            cls = class_map.get(name, name if name in DETECTION_CLASSES else None)
            if cls is None:
                unmapped.add(name)
                continue
            bb = obj.find("bndbox")
            boxes.append([float(bb.findtext(k)) for k in ("xmin", "ymin", "xmax", "ymax")])
            classes.append(cls)
        return boxes, classes, unmapped
    except ET.ParseError as err:
        raise DataError(f"{path}: not valid XML ({err})") from None
    except (AttributeError, TypeError, ValueError):
        raise DataError(f"{path}: an <object> without a numeric <bndbox> xmin/ymin/xmax/ymax") from None


def load_voc(cfg: SourceConfig, progress: bool = True, max_bad_fraction: float = 0.05) -> SampleList:
    """Pascal VOC XML beside each image (NAME.xml next to NAME.jpg) -> detection samples."""
    opts = _options(VocOptions, cfg)
    folder = _existing(cfg.images or cfg.path, "VOC image folder", want_dir=True)
    images = _images_in(folder)
    if not images:
        raise DataError(f"{folder}: no images ({', '.join(IMAGE_SUFFIXES)})")

    parsed: dict[Path, tuple | DataError | None] = {}
    for image in images:
        xml = image.with_suffix(".xml")
        if not xml.is_file():
            parsed[image] = None
            continue
        try:
            parsed[image] = _read_voc(xml, opts.class_map)
        except DataError as err:
            parsed[image] = err
    unmapped = set().union(*(p[2] for p in parsed.values() if isinstance(p, tuple)))
    if unmapped:
        log.warning("%s: object names %s map to no detection class (options.class_map); dropped", folder, sorted(unmapped))
    seen = set().union(*(p[1] for p in parsed.values() if isinstance(p, tuple)))
    labelled = frozenset(opts.labelled_classes if opts.labelled_classes is not None else seen)
    if not labelled:
        raise DataError(f"{folder}: no labelled classes (no XML has a known object; set options.labelled_classes)")

    blocks = _block_groups([p.stem for p in images], opts.block_size)

    def group_of(image: Path) -> str:
        found = re.search(r"imageset_\d+", image.stem)
        if opts.group_by == "imageset" or (opts.group_by == "auto" and found):
            if not found:
                raise DataError(f"{image}: group_by imageset, but the name has no imageset_NNN")
            return found.group(0)
        return image.stem if opts.group_by == "file" else blocks[image.stem]

    def labels_for(entry, xml: Path) -> Callable[[np.ndarray], dict]:
        def labels(image: np.ndarray) -> dict:
            if isinstance(entry, DataError):
                raise entry
            if entry is None:
                classes = labelled if opts.missing_xml == "negative_all" else frozenset({"ball"})
                return {"boxes": _boxes_array([]), "box_classes": [], "det_labelled": classes}
            boxes, classes, _ = entry
            keep = [i for i, c in enumerate(classes) if c in labelled]
            h, w = image.shape[:2]
            boxes = [_check_box(b, h, w, str(xml)) for b in boxes]
            return {"boxes": _boxes_array([boxes[i] for i in keep]), "box_classes": [classes[i] for i in keep], "det_labelled": labelled}

        return labels

    records = [
        _Record(image, image.name, group_of(image), labels_for(entry, image.with_suffix(".xml")))
        for image, entry in parsed.items()
        if entry is not None or opts.missing_xml != "skip"
    ]
    return _materialise(records, cfg, progress, max_bad_fraction)


# ---------------------------------------------------------------------------------------
# seg_masks


class SegMasksOptions(_Options):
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
        return [(_existing(root / opts.image_dir, "image folder", True), _existing(root / opts.mask_dir, "mask folder", True))]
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
        return _lut(opts.index)[mask if mask.ndim == 2 else mask[..., 0]]
    if mask.ndim != 3 or mask.shape[2] < 3:
        raise DataError(f"{where}: encoding bgr_colors needs a 3-channel mask, got shape {mask.shape}")
    out = np.full(mask.shape[:2], SEG_IGNORE, dtype=np.uint8)
    for name, bgr in opts.colors.items():
        out[(mask[..., :3] == np.asarray(bgr, dtype=mask.dtype)).all(axis=2)] = SEGMENTATION_CLASSES.index(name)
    return out


def load_seg_masks(cfg: SourceConfig, progress: bool = True, max_bad_fraction: float = 0.05) -> SampleList:
    """Image + mask pairs (pairs found by mask file: a mask naming a missing image is bad,
    an image without mask is not part of the source) -> segmentation samples."""
    opts = _options(SegMasksOptions, cfg)
    root = _existing(cfg.path, "segmentation data folder", want_dir=True)
    records = []
    for image_dir, mask_dir in _seg_layouts(root, opts):
        by_stem = {p.stem: p for p in _images_in(image_dir)}
        masks = sorted(p for p in mask_dir.iterdir() if p.suffix.lower() == ".png")
        unpaired = sorted(set(by_stem) - {m.stem for m in masks})
        if unpaired:
            log.info("%s: %d images without a mask in %s are left out: %s", image_dir, len(unpaired), mask_dir, unpaired[:5])
        for mask_path in masks:
            image_path = by_stem.get(mask_path.stem, image_dir / (mask_path.stem + ".jpg"))

            def labels(image: np.ndarray, mask_path: Path = mask_path) -> dict:
                mask = _read_mask(mask_path)
                return {"seg": _fit_mask(_decode_mask(mask, opts, mask_path), image, mask_path)}

            records.append(_Record(image_path, image_path.relative_to(root).as_posix(), mask_path.stem, labels))
    if not records:
        raise DataError(f"{root}: no mask files (*.png) found")
    return _materialise(records, cfg, progress, max_bad_fraction)


# ---------------------------------------------------------------------------------------
# torso21

TORSO21_CLASSES = {"ball": "ball", "robot": "robot", "goalpost": "goalpost"}  # obstacles, intersections: ignored


class Torso21Options(_Options):
    # Goal posts are 4-point polygons, often tilted: "foot" centres the box on the midpoint of
    # the two lowest points (the post's foot, the detection anchor) keeping the polygon's
    # width and height; "bounds" is the plain bounding box of the polygon.
    goalpost_box: Literal["foot", "bounds"] = "foot"


def _yaml_load(path: Path):
    loader = getattr(yaml, "CSafeLoader", yaml.SafeLoader)  # the C loader: these files are big
    try:
        with path.open() as f:
            return yaml.load(f, Loader=loader)
    except yaml.YAMLError as err:
        raise DataError(f"{path}: not valid YAML ({err})") from None


def _goalpost_box(points: np.ndarray, mode: str) -> list[float]:
    x1, y1 = points.min(axis=0)
    x2, y2 = points.max(axis=0)
    if mode == "bounds":
        return [x1, y1, x2, y2]
    foot_x = points[np.argsort(points[:, 1])[-2:], 0].mean()
    half = (x2 - x1) / 2
    return [foot_x - half, y1, foot_x + half, y2]


def load_torso21_annotations(path: str | Path, goalpost_box: str = "foot") -> list[dict]:
    """TORSO-21 YAML -> one dict per image (no images read): file, width, height, id, metadata,
    boxes (N, 4) float32 xyxy, box_classes, det_labelled (classes with any entry: in_image
    false = labelled absent), box_attrs {blurred, concealed: per-box bools}."""
    path = _existing(path, "TORSO-21 annotation YAML", want_dir=False)
    tree = _yaml_load(path)
    images = tree.get("images") if isinstance(tree, dict) else None
    if not isinstance(images, dict) or not images:
        raise DataError(f"{path}: expected a top-level 'images' mapping with at least one image")
    out = []
    for name, entry in images.items():
        boxes, classes, blurred, concealed, labelled = [], [], [], [], set()
        try:
            for ann in entry.get("annotations") or []:
                cls = TORSO21_CLASSES.get(ann["type"])
                if cls is None:
                    continue
                labelled.add(cls)
                if not ann["in_image"]:
                    continue
                points = np.asarray(ann["vector"], dtype=np.float64).reshape(-1, 2)
                if cls == "goalpost":
                    boxes.append(_goalpost_box(points, goalpost_box))
                else:
                    boxes.append([*points.min(axis=0), *points.max(axis=0)])
                classes.append(cls)
                blurred.append(bool(ann.get("blurred", False)))
                concealed.append(bool(ann.get("concealed", False)))
            out.append({
                "file": name, "width": int(entry["width"]), "height": int(entry["height"]),
                "id": entry.get("id"), "metadata": entry.get("metadata") or {},
                "boxes": _boxes_array(boxes), "box_classes": classes, "det_labelled": frozenset(labelled),
                "box_attrs": {"blurred": blurred, "concealed": concealed},
            })
        except (KeyError, TypeError, ValueError, AttributeError) as err:
            raise DataError(f"{path}: image {name}: malformed annotation ({type(err).__name__}: {err})") from None
    return out


def torso21_statistics(annotations: list[dict]) -> dict:
    """Counts per class: boxes in the image, images with the class, images where it is
    labelled absent, blurred and concealed boxes."""
    stats = {"images": len(annotations)}
    for cls in TORSO21_CLASSES.values():
        boxes = [(a, i) for a in annotations for i, c in enumerate(a["box_classes"]) if c == cls]
        stats[cls] = {
            "in_image": len(boxes),
            "images_with": sum(1 for a in annotations if cls in a["box_classes"]),
            "images_absent": sum(1 for a in annotations if cls in a["det_labelled"] and cls not in a["box_classes"]),
            "blurred": sum(a["box_attrs"]["blurred"][i] for a, i in boxes),
            "concealed": sum(a["box_attrs"]["concealed"][i] for a, i in boxes),
        }
    return stats


def load_torso21(cfg: SourceConfig, progress: bool = True, max_bad_fraction: float = 0.05) -> SampleList:
    """TORSO-21 YAML + its images (cfg.images, default images/ beside the YAML or the YAML's
    folder) -> detection samples; blurred/concealed flags in meta["box_attrs"]."""
    opts = _options(Torso21Options, cfg)
    annotations = load_torso21_annotations(cfg.path, opts.goalpost_box)
    yaml_dir = Path(cfg.path).parent
    image_dir = _existing(cfg.images or (yaml_dir / "images" if (yaml_dir / "images").is_dir() else yaml_dir), "image folder", True)

    def labels_for(ann: dict) -> Callable[[np.ndarray], dict]:
        def labels(image: np.ndarray) -> dict:
            h, w = image.shape[:2]
            if (ann["height"], ann["width"]) != (h, w):
                raise DataError(f"{image_dir / ann['file']}: the YAML says {ann['width']}x{ann['height']}, the file is {w}x{h}")
            meta = {"torso21_id": ann["id"], "metadata": ann["metadata"], "box_attrs": ann["box_attrs"]}
            return {"boxes": ann["boxes"], "box_classes": ann["box_classes"], "det_labelled": ann["det_labelled"], "meta": meta}

        return labels

    # Images of one recording share the name prefix before the first "-".
    records = [_Record(image_dir / a["file"], a["file"], a["file"].split("-")[0], labels_for(a)) for a in sorted(annotations, key=lambda a: a["file"])]
    return _materialise(records, cfg, progress, max_bad_fraction)


# ---------------------------------------------------------------------------------------
# images, synthetic


class ImagesOptions(_Options):
    recursive: bool = False


def load_images(cfg: SourceConfig, progress: bool = True, max_bad_fraction: float = 0.05) -> SampleList:
    """A folder of images without labels (inference, calibration): every task None."""
    opts = _options(ImagesOptions, cfg)
    folder = _existing(cfg.images or cfg.path, "image folder", want_dir=True)
    paths = _images_in(folder, opts.recursive)
    if not paths:
        raise DataError(f"{folder}: no images ({', '.join(IMAGE_SUFFIXES)})")
    records = [_Record(p, p.relative_to(folder).as_posix(), p.stem, lambda image: {}) for p in paths]
    return _materialise(records, cfg, progress, max_bad_fraction)


def load_synthetic_source(cfg: SourceConfig, progress: bool = True, max_bad_fraction: float = 0.05) -> SampleList:
    """Rendered scenes from unified_net.synth.dataset (imported here so that this module imports
    without the renderer); split and limit apply to its samples like to any source."""
    from unified_net.synth.dataset import load_synthetic

    scenes = load_synthetic(cfg)
    if cfg.split == "all" and cfg.path == "generate":
        return scenes  # rendered on demand (lazy): fresh scenes cost no memory
    return SampleList(_select(list(scenes), cfg), [])


class PackedOptions(_Options):
    source: str | None = None  # the pack's source of this name; None: all of it


def load_packed(cfg: SourceConfig, progress: bool = True, max_bad_fraction: float = 0.05) -> SampleList:
    """A data pack written by `unified_net.training.gpu_recipe pack` (unified_net.data.pack) -> its samples."""
    from unified_net.data.pack import read_pack

    opts = _options(PackedOptions, cfg)
    path = _existing(cfg.path, "data pack", want_dir=False)
    try:
        samples = read_pack(path, opts.source)
    except ValueError as err:
        raise DataError(str(err)) from None
    name = source_name(cfg)
    return SampleList(_select([s.copy_with(source=name) for s in samples], cfg), [])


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
    """Dispatch on cfg.kind; returns the samples (with `.skipped`, the bad files left out)."""
    loader = LOADERS.get(cfg.kind)
    if loader is None:
        raise DataError(f"source {cfg.path}: unknown kind {cfg.kind!r}; known kinds: {', '.join(sorted(LOADERS))}")
    return loader(cfg, progress=progress, max_bad_fraction=max_bad_fraction)
