"""coco_keypoints: COCO keypoint JSON (HumanoidRobotPose quirks handled) -> pose samples.

Reads: cfg.path, a COCO JSON with 'images' (id, file_name, optional width/height/youtube_url),
'annotations' (keypoints as flat x, y, v triples; iscrowd with an RLE or polygon segmentation)
and 'categories' (keypoint names); images from cfg.images, default images/ beside the JSON.
Yields: labels["keypoints"]: core.labels.Keypoints (R, 6, 3) in vocab.KEYPOINT_NAMES order;
labels["boxes"]: the keypoint span of each pose as class "robot", labelling "robot" only with
options.robot_boxes where every pose shows its head and a foot (else no class is labelled);
valid 0 on crowd regions (None without any); meta coco_id, crowd.
Groups: the YouTube video (youtube_url), else blocks of options.ungrouped_block sorted names.
Options (CocoKeypointsOptions): keypoint_names, rename, category, ungrouped_block, robot_boxes.
"""

from __future__ import annotations

import json
import logging
import warnings
from collections.abc import Callable

import numpy as np

from unified_net.core.config import SourceConfig
from unified_net.core.labels import Boxes, Keypoints
from unified_net.core.vocab import KEYPOINT_NAMES
from unified_net.data.sources.common import DataError, Options, Record, SampleList, block_groups, boxes_array, existing, materialise, parse_options

log = logging.getLogger(__name__)


class CocoKeypointsOptions(Options):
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

    from unified_net.metrics.coco_pose import coco_rle

    try:
        rle = coco_rle(segmentation, h, w)
        with warnings.catch_warnings():  # pycocotools' numpy-2 copy= deprecation, not ours
            warnings.simplefilter("ignore", DeprecationWarning)
            return mask_utils.decode(rle).astype(np.uint8)
    except (KeyError, TypeError, ValueError, AttributeError, OverflowError) as err:  # OverflowError: RLE counts past uint32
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
    ignored) with class "robot", labelling no class unless options.robot_boxes labels "robot"
    (in images where every pose shows its head and a foot).
    Crowd regions (iscrowd RLE: robots nobody labelled) become valid=0 pixels.
    """
    opts = parse_options(CocoKeypointsOptions, cfg)
    ann_path = existing(cfg.path, "COCO keypoint JSON", want_dir=False)
    image_dir = existing(cfg.images or ann_path.parent / "images", "image folder", want_dir=True)
    try:
        data = json.loads(ann_path.read_text())
        images, annotations, categories = data["images"], data["annotations"], data.get("categories", [])
    except (json.JSONDecodeError, RecursionError) as err:  # RecursionError: arrays or objects nested thousands deep
        raise DataError(f"{ann_path}: not valid JSON ({'nested too deeply' if isinstance(err, RecursionError) else err})") from None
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

    no_video = block_groups([im["file_name"] for im in images if not im.get("youtube_url")], opts.ungrouped_block, "frames")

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
                if not np.isin(kps[:, 2], (0, 1, 2)).all():
                    odd = sorted({float(v) for v in kps[:, 2] if v not in (0, 1, 2)})
                    raise DataError(f"{where}: annotation {ann.get('id')} has keypoint visibility {', '.join(f'{v:g}' for v in odd)}, not 0, 1 or 2")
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
            # The spans are kept everywhere; only with robot_boxes, in whole images, do they label "robot".
            labelled = {"robot"} if opts.robot_boxes and whole else set()
            return {
                "labels": {"keypoints": Keypoints(keypoints, KEYPOINT_NAMES), "boxes": Boxes(boxes_array(spans), ["robot"] * len(spans), labelled)},
                "valid": (1 - crowd) if crowd.any() else None,
                "meta": {"coco_id": image_info["id"], "crowd": sum(bool(a.get("iscrowd")) for a in anns)},
            }

        return labels

    names_of: dict[object, list[str]] = {}
    for im in images:
        names_of.setdefault(im["id"], []).append(im["file_name"])

    def shared_id(image_info: dict) -> Callable[[np.ndarray], dict]:
        def labels(image: np.ndarray) -> dict:
            raise DataError(f"{ann_path}: image id {image_info['id']!r} is given to {len(names_of[image_info['id']])} images "
                            f"({', '.join(names_of[image_info['id']])}): whose annotations are whose cannot be told")

        return labels

    records = []
    for im in sorted(images, key=lambda im: im["file_name"]):
        url = im.get("youtube_url")
        group = url.split("?")[0] if url else no_video[im["file_name"]]
        labels = shared_id(im) if len(names_of[im["id"]]) > 1 else labels_for(im, by_image.get(im["id"], []))
        records.append(Record(image_dir / im["file_name"], im["file_name"], group, labels))
    return materialise(records, cfg, progress, max_bad_fraction)
