"""voc: Pascal VOC XML beside each image (NAME.xml next to NAME.jpg) -> detection samples.

Reads: the images of cfg.images or cfg.path (not recursive) and each one's <object> <name>
and <bndbox> xmin/ymin/xmax/ymax.
Yields: labels["boxes"]: core.labels.Boxes, xyxy pixels clipped to the image, classes the
object names through class_map (other names as they are; the configured tasks' check names
those no task reads), labelled = labelled_classes (default: every class in the source's XMLs). An image without an XML is a negative for all labelled
classes, for the ball only, or left out (missing_xml); a broken XML is a bad record.
Groups: imageset_NNN in the name, else blocks of block_size sorted names, or the file (group_by).
Options (VocOptions): missing_xml, labelled_classes, class_map, group_by, block_size.
"""

from __future__ import annotations

import logging
import re
import xml.etree.ElementTree as ET
from collections.abc import Callable
from pathlib import Path
from typing import Literal

import numpy as np

from unified_net.core.config import SourceConfig
from unified_net.core.labels import Boxes
from unified_net.data.sources.common import (
    DataError,
    Options,
    Record,
    SampleList,
    block_groups,
    boxes_array,
    check_box,
    existing,
    images_in,
    materialise,
    parse_options,
)
from unified_net.io.image_limits import IMAGE_SUFFIXES

log = logging.getLogger(__name__)


class VocOptions(Options):
    # An image without an XML: negative for all labelled classes, negative for the ball only,
    # or not a sample at all.
    missing_xml: Literal["negative_all", "negative_ball", "skip"] = "skip"
    labelled_classes: list[str] | None = None  # None: every class that occurs in the source's XMLs
    class_map: dict[str, str | None] = {}  # XML object name -> class name (None: drop; unmapped names stay as they are)
    group_by: Literal["auto", "imageset", "block", "file"] = "auto"  # auto: imageset_NNN if named so, else block
    block_size: int = 25


def _read_voc(path: Path, class_map: dict[str, str | None]) -> tuple[list[list[float]], list[str], set[str]]:
    """VOC XML -> (boxes xyxy, mapped classes, names dropped by class_map)."""
    try:
        root = ET.parse(path).getroot()
        boxes, classes, dropped = [], [], set()
        for obj in root.iter("object"):
            name = (obj.findtext("name") or "").strip()
            cls = class_map.get(name, name)
            if cls is None:
                dropped.add(name)
                continue
            bb = obj.find("bndbox")
            boxes.append([float(bb.findtext(k)) for k in ("xmin", "ymin", "xmax", "ymax")])
            classes.append(cls)
        return boxes, classes, dropped
    except ET.ParseError as err:
        raise DataError(f"{path}: not valid XML ({err})") from None
    except (AttributeError, TypeError, ValueError):
        raise DataError(f"{path}: an <object> without a numeric <bndbox> xmin/ymin/xmax/ymax") from None


def load_voc(cfg: SourceConfig, progress: bool = True, max_bad_fraction: float = 0.05) -> SampleList:
    """Pascal VOC XML beside each image (NAME.xml next to NAME.jpg) -> detection samples."""
    opts = parse_options(VocOptions, cfg)
    folder = existing(cfg.images or cfg.path, "VOC image folder", want_dir=True)
    images = images_in(folder)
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
    seen = set().union(*(p[1] for p in parsed.values() if isinstance(p, tuple)))
    labelled = frozenset(opts.labelled_classes if opts.labelled_classes is not None else seen)
    if not labelled:
        broken = [str(p) for p in parsed.values() if isinstance(p, DataError)]
        if broken:  # the classes would have come from those files: name them, not the symptom
            raise DataError(f"{folder}: no readable XML names an object; {len(broken)} unreadable, e.g. {broken[0]}")
        raise DataError(f"{folder}: no labelled classes (no XML has a known object; set options.labelled_classes)")

    blocks = block_groups([p.stem for p in images], opts.block_size)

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
                return {"labels": {"boxes": Boxes(boxes_array([]), (), classes)}}
            boxes, classes, _ = entry
            keep = [i for i, c in enumerate(classes) if c in labelled]
            h, w = image.shape[:2]
            boxes = [check_box(b, h, w, str(xml)) for b in boxes]
            return {"labels": {"boxes": Boxes(boxes_array([boxes[i] for i in keep]), [classes[i] for i in keep], labelled)}}

        return labels

    records = [
        Record(image, image.name, group_of(image), labels_for(entry, image.with_suffix(".xml")))
        for image, entry in parsed.items()
        if entry is not None or opts.missing_xml != "skip"
    ]
    unlabelled = [image.name for image, entry in parsed.items() if entry is None]
    if unlabelled and opts.missing_xml == "skip":
        # A warning where skipping is the default; a config that chose it (e.g. bonn_ball, whose
        # frames without an XML are unlabelled, not negatives) is only told the count.
        chosen = "missing_xml" in opts.model_fields_set
        log.log(logging.INFO if chosen else logging.WARNING, "%s: %d of %d images have no XML and are left out (e.g. %s; options.missing_xml: "
                "negative_all or negative_ball takes them as negatives)", folder, len(unlabelled), len(images), unlabelled[0])
    return materialise(records, cfg, progress, max_bad_fraction)
