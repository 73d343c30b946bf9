"""A packed copy of training data: every sample of some sources in one small zip file, for a
machine that lacks the data folder (a rented GPU) or for fast start-up.

Layout: `index.json` (format, and per sample its source name, id, group and labels by name,
each with its kind and its JSON form, core.labels) plus `NNNNNN.jpg` (the image, resized so
its short side is at most `short_side`, JPEG), `NNNNNN.<label>.png` / `NNNNNN.valid.png`
(mask labels and the validity mask, nearest-neighbour resized, PNG). Labels are scaled with the image. Only plain data: JSON, JPEG and PNG.
Read back with the data source kind `packed` (options.source picks one source of the pack).
"""

from __future__ import annotations

import json
import zipfile
from collections.abc import Iterable, Sequence
from pathlib import Path

import cv2
import numpy as np

from unified_net.core.labels import KINDS, Boxes, Keypoints, Mask, kind_of
from unified_net.core.outputs import staged
from unified_net.core.sample import Sample
from unified_net.core.vocab import KEYPOINT_NAMES, SEG_IGNORE, SEGMENTATION_CLASSES

FORMAT = "unified-net-pack-2"  # labels by name and kind (core.labels)
OLD_FORMAT = "unified-net-pack-1"  # fixed fields boxes, box_classes, det_labelled, keypoints, seg; still read


def _resize(sample: Sample, short_side: int) -> Sample:
    """The sample with its image at most `short_side` on the short side (labels scaled)."""
    scale = min(1.0, short_side / min(sample.height, sample.width))
    if scale >= 1.0:
        return sample
    w, h = round(sample.width * scale), round(sample.height * scale)
    affine = np.diag([scale, scale, 1.0])
    return sample.copy_with(
        image=cv2.resize(sample.image, (w, h), interpolation=cv2.INTER_AREA),
        labels={n: label.resized((w, h)) if isinstance(label, Mask) else label.warp(affine, (h, w), False) for n, label in sample.labels.items()},
        valid=None if sample.valid is None else cv2.resize(sample.valid, (w, h), interpolation=cv2.INTER_NEAREST),
    )


def _png(mask: np.ndarray) -> bytes:
    ok, data = cv2.imencode(".png", mask)
    if not ok:
        raise ValueError("a mask could not be encoded as PNG")
    return data.tobytes()


def write_pack(out: str | Path, sources: Iterable[tuple[str, Sequence[Sample]]], short_side: int, quality: int = 90) -> dict:
    """(name, samples) pairs -> one zip at `out` (written beside it, then renamed).
    -> {"samples": N, "bytes": size, "per_source": {name: N}}."""
    out = Path(out)
    entries, per_source = [], {}
    # The zip closes first, then the temporary is renamed over `out` (removed on any failure).
    with staged(out) as tmp, zipfile.ZipFile(tmp, "w", compression=zipfile.ZIP_STORED) as z:  # JPEG/PNG do not compress further
        for name, samples in sources:
            per_source[name] = len(samples)
            for sample in samples:
                key = f"{len(entries):06d}"
                small = _resize(sample, short_side)
                ok, jpeg = cv2.imencode(".jpg", small.image, [cv2.IMWRITE_JPEG_QUALITY, quality])
                if not ok:
                    raise ValueError(f"source {name} image {sample.image_id}: could not be encoded as JPEG")
                z.writestr(f"{key}.jpg", jpeg.tobytes())
                entry = {"key": key, "source": name, "image_id": sample.image_id, "group": sample.group, "labels": {}}
                for label_name, label in small.labels.items():
                    entry["labels"][label_name] = {"kind": kind_of(label), **label.to_json()}
                    if isinstance(label, Mask):
                        z.writestr(f"{key}.{label_name}.png", _png(label.values))
                if small.valid is not None:
                    z.writestr(f"{key}.valid.png", _png(small.valid))
                    entry["valid"] = True
                entries.append(entry)
        z.writestr("index.json", json.dumps({"format": FORMAT, "short_side": short_side, "samples": entries}))
    return {"samples": len(entries), "bytes": out.stat().st_size, "per_source": per_source}


def _old_labels(e: dict, mask: np.ndarray | None) -> dict:
    """A unified-net-pack-1 entry's fixed label fields -> labels by name."""
    labels = {}
    if "boxes" in e and e.get("det_labelled") is not None:
        labels["boxes"] = Boxes(np.asarray(e["boxes"], np.float32), e.get("box_classes") or [], e["det_labelled"])
    if "keypoints" in e:
        labels["keypoints"] = Keypoints(np.asarray(e["keypoints"], np.float32), KEYPOINT_NAMES)
    if mask is not None:
        labels["segmentation"] = Mask(mask, SEGMENTATION_CLASSES, SEG_IGNORE)
    return labels


def read_pack(path: str | Path, source: str | None = None) -> list[Sample]:
    """A pack (or the samples of one of its sources) -> decoded Samples."""
    path = Path(path)
    try:
        z = zipfile.ZipFile(path)
        index = json.loads(z.read("index.json"))
    except (OSError, zipfile.BadZipFile, KeyError, json.JSONDecodeError) as err:
        raise ValueError(f"{path}: not a unified-net data pack ({err})") from None
    if index.get("format") not in (FORMAT, OLD_FORMAT):
        raise ValueError(f"{path}: not a unified-net data pack (format {index.get('format')!r}, expected {FORMAT})")
    entries = [e for e in index["samples"] if source is None or e["source"] == source]
    if source is not None and not entries:
        names = sorted({e["source"] for e in index["samples"]})
        raise ValueError(f"{path}: holds no source named {source!r} (it has: {', '.join(names)})")

    def decode(name: str, flags: int) -> np.ndarray:
        image = cv2.imdecode(np.frombuffer(z.read(name), np.uint8), flags)
        if image is None:
            raise ValueError(f"{path}: {name} is not a decodable image")
        return image

    def labels_of(e: dict) -> dict:
        if "labels" not in e:
            return _old_labels(e, decode(f"{e['key']}.seg.png", cv2.IMREAD_UNCHANGED) if e.get("seg") else None)
        labels = {}
        for name, d in e["labels"].items():
            if d.get("kind") not in KINDS:
                raise ValueError(f"{path}: sample {e['key']} label {name!r} has an unknown kind {d.get('kind')!r} (known: {', '.join(KINDS)})")
            if d["kind"] == "mask":
                labels[name] = Mask.from_json(d, decode(f"{e['key']}.{name}.png", cv2.IMREAD_UNCHANGED))
            else:
                labels[name] = KINDS[d["kind"]].from_json(d)
        return labels

    samples = []
    with z:
        for e in entries:
            k = e["key"]
            samples.append(
                Sample(
                    image=decode(f"{k}.jpg", cv2.IMREAD_COLOR),
                    source=e["source"],
                    image_id=e["image_id"],
                    group=e["group"],
                    labels=labels_of(e),
                    valid=decode(f"{k}.valid.png", cv2.IMREAD_UNCHANGED) if e.get("valid") else None,
                )
            )
    return samples
