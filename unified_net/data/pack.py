"""A packed copy of training data: every sample of some sources in one small zip file, for a
machine that lacks the data folder (a rented GPU) or for fast start-up.

Layout: `index.json` (format, and per sample its source name, id, group, size and labels as
JSON lists) plus `NNNNNN.jpg` (the image, resized so its short side is at most `short_side`,
JPEG), `NNNNNN.seg.png` / `NNNNNN.valid.png` (label and validity masks, nearest-neighbour
resized, PNG). Labels are scaled with the image. Only plain data: JSON, JPEG and PNG.
Read back with the data source kind `packed` (options.source picks one source of the pack).
"""

from __future__ import annotations

import json
import zipfile
from collections.abc import Iterable, Sequence
from pathlib import Path

import cv2
import numpy as np

from unified_net.core.outputs import staged
from unified_net.core.sample import Sample
from unified_net.core.vocab import KEYPOINT_NAMES

FORMAT = "unified-net-pack-1"


def _resize(sample: Sample, short_side: int) -> tuple[Sample, float]:
    """The sample with its image at most `short_side` on the short side (labels scaled)."""
    scale = min(1.0, short_side / min(sample.height, sample.width))
    if scale >= 1.0:
        return sample, 1.0
    w, h = round(sample.width * scale), round(sample.height * scale)
    changes: dict = {"image": cv2.resize(sample.image, (w, h), interpolation=cv2.INTER_AREA)}
    for name in ("seg", "valid"):
        mask = getattr(sample, name)
        if mask is not None:
            changes[name] = cv2.resize(mask, (w, h), interpolation=cv2.INTER_NEAREST)
    if sample.boxes is not None:
        changes["boxes"] = np.asarray(sample.boxes, np.float32) * scale
    if sample.keypoints is not None:
        kps = np.asarray(sample.keypoints, np.float32).copy()
        kps[..., :2] *= scale
        changes["keypoints"] = kps
    return sample.copy_with(**changes), scale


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
                small, _ = _resize(sample, short_side)
                ok, jpeg = cv2.imencode(".jpg", small.image, [cv2.IMWRITE_JPEG_QUALITY, quality])
                if not ok:
                    raise ValueError(f"source {name} image {sample.image_id}: could not be encoded as JPEG")
                z.writestr(f"{key}.jpg", jpeg.tobytes())
                entry = {"key": key, "source": name, "image_id": sample.image_id, "group": sample.group}
                if small.boxes is not None:
                    entry["boxes"] = np.asarray(small.boxes, np.float32).reshape(-1, 4).tolist()
                    entry["box_classes"] = list(small.box_classes or [])
                if small.det_labelled is not None:
                    entry["det_labelled"] = sorted(small.det_labelled)
                if small.keypoints is not None:
                    entry["keypoints"] = np.asarray(small.keypoints, np.float32).tolist()
                for mask in ("seg", "valid"):
                    if getattr(small, mask) is not None:
                        z.writestr(f"{key}.{mask}.png", _png(getattr(small, mask)))
                        entry[mask] = True
                entries.append(entry)
        z.writestr("index.json", json.dumps({"format": FORMAT, "short_side": short_side, "samples": entries}))
    return {"samples": len(entries), "bytes": out.stat().st_size, "per_source": per_source}


def read_pack(path: str | Path, source: str | None = None) -> list[Sample]:
    """A pack (or the samples of one of its sources) -> decoded Samples."""
    path = Path(path)
    try:
        z = zipfile.ZipFile(path)
        index = json.loads(z.read("index.json"))
    except (OSError, zipfile.BadZipFile, KeyError, json.JSONDecodeError) as err:
        raise ValueError(f"{path}: not a unified-net data pack ({err})") from None
    if index.get("format") != FORMAT:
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
                    boxes=np.asarray(e["boxes"], np.float32).reshape(-1, 4) if "boxes" in e else None,
                    box_classes=e.get("box_classes"),
                    det_labelled=frozenset(e["det_labelled"]) if "det_labelled" in e else None,
                    keypoints=np.asarray(e["keypoints"], np.float32).reshape(-1, len(KEYPOINT_NAMES), 3) if "keypoints" in e else None,
                    seg=decode(f"{k}.seg.png", cv2.IMREAD_UNCHANGED) if e.get("seg") else None,
                    valid=decode(f"{k}.valid.png", cv2.IMREAD_UNCHANGED) if e.get("valid") else None,
                )
            )
    return samples
