"""Synthetic datasets: a lazy source of scenes rendered on demand, and COCO folders on disk.

In: count, seed, image width/height in pixels, league (load_synthetic: a SourceConfig). Out:
SyntheticSource, a Sequence of Samples (item i = render_scene(default_rng([seed, i])));
write_dataset: DIR/images/NNNNNN.jpg, DIR/masks/NNNNNN.png (index PNG: 0 background, 1 field,
2 lines), DIR/annotations.json (COCO: bbox [x, y, w, h] pixels, robot keypoints [x, y, v] * 6)
and DIR/COMPLETE; load_synthetic: such a folder read back as Samples, or a SyntheticSource.
"""

from __future__ import annotations

import json
from collections.abc import Iterator, Sequence
from pathlib import Path

import cv2
import numpy as np
from tqdm import tqdm

from unified_net.core.config import SourceConfig
from unified_net.core.labels import scene_labels
from unified_net.core.outputs import free_space, guard_outputs, staged
from unified_net.core.sample import Sample
from unified_net.core.vocab import DETECTION_CLASSES, KEYPOINT_NAMES, SKELETON
from unified_net.synth.field import SynthError, league_spec
from unified_net.synth.scenes import render_scene

CATEGORY_IDS = {name: i + 1 for i, name in enumerate(DETECTION_CLASSES)}
ANNOTATIONS_FILE = "annotations.json"
COMPLETE_FILE = "COMPLETE"  # written last: a folder without it was not finished


def coco_categories() -> list[dict]:
    """COCO categories ball, goalpost, robot; robot carries the keypoints and the 1-based skeleton."""
    cats = [{"id": CATEGORY_IDS[name], "name": name, "supercategory": "robocup"} for name in DETECTION_CLASSES]
    robot = cats[CATEGORY_IDS["robot"] - 1]
    robot["keypoints"] = list(KEYPOINT_NAMES)
    robot["skeleton"] = [[a + 1, b + 1] for a, b in SKELETON]
    return cats


def coco_annotations(sample: Sample, image_id: int, first_id: int) -> list[dict]:
    """The COCO annotations of one sample: bbox [x, y, w, h], robots with flat keypoints
    [x, y, v] * 6 (in the order of the sample's robot boxes)."""
    anns, robot = [], 0
    boxes, keypoints = sample.labels["boxes"], sample.labels["keypoints"].xyv
    for box, cls in zip(boxes.xyxy, boxes.classes):
        x0, y0, x1, y1 = (float(v) for v in box)
        ann = {
            "id": first_id + len(anns), "image_id": image_id, "category_id": CATEGORY_IDS[cls],
            "bbox": [round(x0, 3), round(y0, 3), round(x1 - x0, 3), round(y1 - y0, 3)],
            "area": round((x1 - x0) * (y1 - y0), 3), "iscrowd": 0,
        }
        if cls == "robot":
            kps = keypoints[robot]
            robot += 1
            ann["keypoints"] = [round(float(v), 3) if j % 3 < 2 else int(v) for j, v in enumerate(kps.reshape(-1))]
            ann["num_keypoints"] = int((kps[:, 2] > 0).sum())
        anns.append(ann)
    return anns


class SyntheticSource(Sequence):
    """`count` scenes rendered on demand: item i is render_scene(default_rng([seed, i]))
    every time it is asked for (nothing is kept), so a training run can draw as many fresh,
    reproducible scenes as it likes. Slicing gives another lazy SyntheticSource."""

    def __init__(self, count: int, seed: int = 0, width: int = 640, height: int = 480, league: str = "kid", marks: bool = False, _indices: range | None = None):
        if count < 0:
            raise SynthError(f"count must be >= 0, got {count}")
        league_spec(league)
        if width < 16 or height < 16:
            raise SynthError(f"image size {width}x{height} is too small (at least 16x16)")
        self.count, self.seed, self.width, self.height, self.league, self.marks = count, seed, width, height, league, marks
        self.indices = range(count) if _indices is None else _indices

    def __len__(self) -> int:
        return len(self.indices)

    def __getitem__(self, item):
        if isinstance(item, slice):
            return SyntheticSource(self.count, self.seed, self.width, self.height, self.league, self.marks, self.indices[item])
        i = self.indices[item]
        sample = render_scene(np.random.default_rng([self.seed, i]), self.width, self.height, self.league, group=f"synth:{self.seed}:{i}", marks=self.marks)
        sample.image_id = f"{i:06d}"
        return sample

    def __iter__(self) -> Iterator[Sample]:
        for k in range(len(self)):
            yield self[k]


def dataset_problem(folder: Path) -> str | None:
    """None when `folder` is a complete dataset written by write_dataset (its annotations and
    COMPLETE marker present), else why it is not one: --overwrite replaces only such a folder."""
    missing = [name for name in (ANNOTATIONS_FILE, COMPLETE_FILE) if not (folder / name).is_file()]
    return f"not a dataset written by `unified-net synth` (no {' or '.join(missing)})" if missing else None


def write_dataset(out_dir: str | Path, count: int, seed: int, width: int = 640, height: int = 480, progress: bool = True,
                  league: str = "kid", quality: int = 92, overwrite: bool = False) -> Path:
    """Render `count` scenes into out_dir: images/NNNNNN.jpg, masks/NNNNNN.png (index PNG,
    vocab.SEGMENTATION_CLASSES values) and annotations.json (COCO: bbox [x, y, w, h], robot
    keypoints; each image entry also names its mask file and group). Image i is the same
    scene as SyntheticSource(count, seed, ...)[i]. Returns the annotation file's path."""
    out = Path(out_dir)
    if not 1 <= quality <= 100:
        raise SynthError(f"JPEG quality must lie in 1..100, got {quality}")
    source = SyntheticSource(count, seed, width, height, league)
    # Rendered into a temporary folder beside `out` and renamed over it at the end, so the
    # folder is complete or absent (or the previous dataset), never images of one seed under
    # the labels of another.
    with guard_outputs({"--out": out}, overwrite=overwrite, folders=True, ours=dataset_problem), staged(out) as tmp:
        (tmp / "images").mkdir(parents=True)
        (tmp / "masks").mkdir()
        images, annotations = [], []
        for i, sample in enumerate(tqdm(source, total=len(source), desc="rendering", unit="img", disable=None if progress else True)):
            name = f"{i:06d}"
            if not cv2.imwrite(str(tmp / "images" / f"{name}.jpg"), sample.image, [cv2.IMWRITE_JPEG_QUALITY, quality]):
                raise SynthError(f"{out / 'images' / (name + '.jpg')}: could not write the image ({free_space(out.parent)})")
            if not cv2.imwrite(str(tmp / "masks" / f"{name}.png"), sample.labels["segmentation"].values):
                raise SynthError(f"{out / 'masks' / (name + '.png')}: could not write the mask ({free_space(out.parent)})")
            images.append({"id": i + 1, "file_name": f"{name}.jpg", "mask_file": f"{name}.png", "width": width, "height": height, "group": sample.group, "camera": sample.meta["camera"]})
            annotations += coco_annotations(sample, i + 1, len(annotations) + 1)
        info = {"description": "unified-net synthetic RoboCup scenes", "seed": seed, "count": count, "league": league, "width": width, "height": height,
                "images_dir": "images", "masks_dir": "masks", "segmentation_classes": ["background", "field", "lines"]}
        (tmp / ANNOTATIONS_FILE).write_text(json.dumps({"info": info, "images": images, "categories": coco_categories(), "annotations": annotations}))
        (tmp / COMPLETE_FILE).write_text(json.dumps({"images": count}) + "\n")
    return out / ANNOTATIONS_FILE


DEFAULT_SCENES = 100


def _generate_options(cfg: SourceConfig) -> dict:
    allowed = {"count", "seed", "width", "height", "league", "marks"}
    unknown = sorted(set(cfg.options) - allowed)
    if unknown:
        raise SynthError(f"source synthetic:{cfg.path}: unknown option(s) {', '.join(unknown)} (known: {', '.join(sorted(allowed))})")
    opts = dict(cfg.options)
    # Without a count (e.g. `eval --data synthetic:generate`): the source's limit, else as many
    # scenes as configs/unified.yaml validates on.
    opts.setdefault("count", cfg.limit if cfg.limit is not None else DEFAULT_SCENES)
    for key in ("count", "seed", "width", "height"):
        if key in opts and not isinstance(opts[key], int):
            raise SynthError(f"source synthetic:{cfg.path}: options.{key} must be an integer, got {opts[key]!r}")
    if not isinstance(opts.get("marks", False), bool):
        raise SynthError(f"source synthetic:{cfg.path}: options.marks must be true or false, got {opts['marks']!r}")
    return opts


def load_synthetic(cfg: SourceConfig) -> Sequence[Sample]:
    """A synthetic source. cfg.path "generate": scenes rendered on the fly, options count
    (default: cfg.limit, else DEFAULT_SCENES), seed, width, height, league, marks (the field's
    L/T/X marks labelled as boxes too) -> a lazy SyntheticSource. Otherwise cfg.path
    is a folder written by write_dataset -> the decoded samples (cfg.limit applies)."""
    if cfg.path == "generate":
        source = SyntheticSource(**_generate_options(cfg))
        return source if cfg.limit is None else source[: cfg.limit]
    if cfg.options:
        raise SynthError(f"source synthetic:{cfg.path}: a dataset folder takes no options, got {', '.join(sorted(cfg.options))}")
    folder = Path(cfg.path)
    ann_path = folder / ANNOTATIONS_FILE
    if not folder.is_dir():
        raise SynthError(f"{folder}: synthetic dataset folder not found (or use path: generate)")
    if not ann_path.is_file():
        raise SynthError(f"{ann_path}: not found; {folder} is not a folder written by `unified-net synth --out`")
    if not (folder / COMPLETE_FILE).is_file():
        raise SynthError(f"{folder}: incomplete synthetic dataset (no {COMPLETE_FILE} marker: its writing was interrupted); render it again with `unified-net synth --out {folder} --overwrite`")
    try:
        data = json.loads(ann_path.read_text())
        images, annotations, categories = data["images"], data["annotations"], data["categories"]
    except (json.JSONDecodeError, RecursionError) as err:  # RecursionError: arrays or objects nested thousands deep
        raise SynthError(f"{ann_path}: not valid JSON ({'nested too deeply' if isinstance(err, RecursionError) else err})") from None
    except (KeyError, TypeError):
        raise SynthError(f"{ann_path}: needs 'images', 'annotations' and 'categories' lists") from None
    if not images:
        raise SynthError(f"{ann_path}: the annotation file lists no images")
    names = {c["id"]: c["name"] for c in categories}
    bad = sorted(set(names.values()) - set(DETECTION_CLASSES))
    if bad:
        raise SynthError(f"{ann_path}: unknown categories {bad}")
    by_image: dict[int, list[dict]] = {}
    for ann in annotations:
        by_image.setdefault(ann["image_id"], []).append(ann)
    if cfg.limit is not None:
        images = images[: cfg.limit]
    name = cfg.name or folder.name
    samples = []
    for im in images:
        image_path, mask_path = folder / "images" / im["file_name"], folder / "masks" / im["mask_file"]
        image = cv2.imread(str(image_path), cv2.IMREAD_COLOR)
        if image is None:
            raise SynthError(f"{image_path}: missing or not a decodable image (listed in {ann_path})")
        seg = cv2.imread(str(mask_path), cv2.IMREAD_UNCHANGED)
        if seg is None or seg.ndim != 2 or seg.shape != image.shape[:2] or seg.max(initial=0) > 2:
            raise SynthError(f"{mask_path}: missing, unreadable, not a single-channel {image.shape[1]}x{image.shape[0]} index mask, or values above 2")
        boxes, classes, keypoints = [], [], []
        for ann in by_image.get(im["id"], []):
            x, y, w, h = ann["bbox"]
            boxes.append([x, y, x + w, y + h])
            classes.append(names[ann["category_id"]])
            if classes[-1] == "robot":
                kps = np.asarray(ann.get("keypoints", []), np.float32)
                if kps.size != 3 * len(KEYPOINT_NAMES):
                    raise SynthError(f"{ann_path}: annotation {ann['id']} has {kps.size // 3} keypoints, expected {len(KEYPOINT_NAMES)}")
                keypoints.append(kps.reshape(-1, 3))
        samples.append(Sample(
            image=image, source=name, image_id=Path(im["file_name"]).stem, group=im.get("group", im["file_name"]),
            labels=scene_labels(np.asarray(boxes, np.float32).reshape(-1, 4), classes, np.asarray(keypoints, np.float32).reshape(-1, len(KEYPOINT_NAMES), 3), seg),
            meta={"camera": im.get("camera")},
        ))
    return samples
