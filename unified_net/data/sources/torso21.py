"""torso21: TORSO-21 YAML + its images -> detection samples.

Reads: cfg.path, a YAML with 'images': {file: {width, height, id, metadata, annotations:
[{type, in_image, vector, blurred, concealed}]}}; images from cfg.images, default images/
beside the YAML or the YAML's folder. Balls and robots become their points' bounds, goal
posts (4-point polygons) a box at the post's foot or the bounds (goalpost_box); obstacles
are ignored; L/T/X line intersections become points.
Yields: labels["boxes"]: core.labels.Boxes (classes ball, goalpost, robot; labelled = the
classes with any entry, in_image false: labelled absent; attrs blurred, concealed),
labels["marks"]: Points of the intersections (classes L, T, X) where the image has any; meta
torso21_id, metadata. Groups: the name prefix before the first "-" (one recording).
Options (Torso21Options): goalpost_box. Also `load_torso21_annotations` (no images read)
and `torso21_statistics`.
"""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path
from typing import Literal

import numpy as np
import yaml

from unified_net.core.config import SourceConfig
from unified_net.core.labels import Boxes, Points
from unified_net.core.yaml_io import load_yaml_file
from unified_net.data.sources.common import DataError, Options, Record, SampleList, boxes_array, existing, materialise, parse_options

TORSO21_CLASSES = {"ball": "ball", "robot": "robot", "goalpost": "goalpost"}  # obstacles: ignored
TORSO21_MARKS = {"L-Intersection": "L", "T-Intersection": "T", "X-Intersection": "X"}


class Torso21Options(Options):
    # Goal posts are 4-point polygons, often tilted: "foot" centres the box on the midpoint of
    # the two lowest points (the post's foot, the detection anchor) keeping the polygon's
    # width and height; "bounds" is the plain bounding box of the polygon.
    goalpost_box: Literal["foot", "bounds"] = "foot"


def _yaml_load(path: Path):
    try:
        return load_yaml_file(path)
    except UnicodeDecodeError as err:
        raise DataError(f"{path}: not UTF-8 text (byte {err.start})") from None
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
    false = labelled absent), box_attrs {blurred, concealed: per-box bools}, marks (M, 2)
    float32 intersection points, mark_classes (L/T/X) and marks_labelled."""
    path = existing(path, "TORSO-21 annotation YAML", want_dir=False)
    tree = _yaml_load(path)
    images = tree.get("images") if isinstance(tree, dict) else None
    if not isinstance(images, dict) or not images:
        raise DataError(f"{path}: expected a top-level 'images' mapping with at least one image")
    out = []
    for name, entry in images.items():
        boxes, classes, blurred, concealed, labelled = [], [], [], [], set()
        marks, mark_classes, marks_labelled = [], [], set()
        try:
            for ann in entry.get("annotations") or []:
                if ann["type"] in TORSO21_MARKS:
                    marks_labelled.add(TORSO21_MARKS[ann["type"]])
                    if ann["in_image"]:
                        marks.append(np.asarray(ann["vector"], dtype=np.float64).reshape(-1, 2)[0])
                        mark_classes.append(TORSO21_MARKS[ann["type"]])
                    continue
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
                "boxes": boxes_array(boxes), "box_classes": classes, "det_labelled": frozenset(labelled),
                "box_attrs": {"blurred": blurred, "concealed": concealed},
                "marks": np.asarray(marks, np.float32).reshape(-1, 2), "mark_classes": mark_classes, "marks_labelled": frozenset(marks_labelled),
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
    folder) -> detection samples (blurred/concealed flags as the boxes' attrs) and marks."""
    opts = parse_options(Torso21Options, cfg)
    annotations = load_torso21_annotations(cfg.path, opts.goalpost_box)
    yaml_dir = Path(cfg.path).parent
    image_dir = existing(cfg.images or (yaml_dir / "images" if (yaml_dir / "images").is_dir() else yaml_dir), "image folder", True)

    def labels_for(ann: dict) -> Callable[[np.ndarray], dict]:
        def labels(image: np.ndarray) -> dict:
            h, w = image.shape[:2]
            if (ann["height"], ann["width"]) != (h, w):
                raise DataError(f"{image_dir / ann['file']}: the YAML says {ann['width']}x{ann['height']}, the file is {w}x{h}")
            found = {"boxes": Boxes(ann["boxes"], ann["box_classes"], ann["det_labelled"], {k: tuple(v) for k, v in ann["box_attrs"].items()})}
            if ann["marks_labelled"]:
                found["marks"] = Points(ann["marks"], ann["mark_classes"], ann["marks_labelled"])
            return {"labels": found, "meta": {"torso21_id": ann["id"], "metadata": ann["metadata"]}}

        return labels

    # Images of one recording share the name prefix before the first "-".
    records = [Record(image_dir / a["file"], a["file"], a["file"].split("-")[0], labels_for(a)) for a in sorted(annotations, key=lambda a: a["file"])]
    return materialise(records, cfg, progress, max_bad_fraction)
