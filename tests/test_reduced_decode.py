"""Large JPEGs are decoded at 1/2, 1/4 or 1/8 of their size when the network input is that much
smaller (libjpeg's DCT scaling), and the results stay in the original image's pixels. Real frames
from ../shared/data/frames, scaled up 4x and written as JPEG here; the shipped model."""

from __future__ import annotations

import json

import cv2
import numpy as np
import pytest

from unified_net.cli.main import main
from unified_net.io import image_limits
from unified_net.io.image_sources import ImageSource


@pytest.fixture(scope="module")
def large_and_small(shared_data, tmp_path_factory):
    """Folders holding frame0256.jpg (640x360) as it is and scaled 4x (2560x1440)."""
    root = tmp_path_factory.mktemp("reduced")
    small, large = root / "small", root / "large"
    small.mkdir()
    large.mkdir()
    image = cv2.imread(str(shared_data / "frames" / "frame0256.jpg"))
    (small / "f.jpg").write_bytes((shared_data / "frames" / "frame0256.jpg").read_bytes())
    big = cv2.resize(image, (2560, 1440), interpolation=cv2.INTER_CUBIC)
    cv2.imwrite(str(large / "f.jpg"), big, [cv2.IMWRITE_JPEG_QUALITY, 95])
    cv2.imwrite(str(large / "f.png"), big)
    return small, large


def test_a_large_jpeg_is_decoded_reduced_only_where_the_network_input_allows(large_and_small):
    _, large = large_and_small
    jpeg, png = list(ImageSource(large, short_side=288))  # f.jpg, f.png
    # 2560x1440 goes onto a 512x320 input (scale 0.2): 1/4 (640x360) is still larger than that.
    assert (jpeg.reduction, jpeg.original_hw, jpeg.image.shape) == (4, (1440, 2560), (360, 640, 3))
    assert (png.reduction, png.original_hw, png.image.shape) == (1, None, (1440, 2560, 3))  # PNG: no reduced decoding
    assert jpeg.encoded == (large / "f.jpg").read_bytes()  # what the writers copy stays the original
    full = next(iter(ImageSource(large)))  # no network size known: decoded whole
    assert (full.reduction, full.image.shape) == (1, (1440, 2560, 3))
    big = next(iter(ImageSource(large, short_side=1152)))  # a 2048x1152 input: 1/2 would be too small
    assert big.reduction == 1


def test_the_pixel_limit_applies_to_the_original_size_even_when_decoded_reduced(large_and_small, monkeypatch):
    """Results are made at the original size (the parser's grids, the segmentation map), so a
    reduced decode does not lift the limit: a 16000x16000 JPEG decoded at 1/8 took 4 GB in parsing."""
    _, large = large_and_small
    monkeypatch.setattr(image_limits, "MAX_PIXELS", 4_000_000)  # 2560x1440 = 3.7 MP is below it
    jpeg = next(iter(ImageSource(large, short_side=288)))
    assert jpeg.reduction == 4 and jpeg.image is not None
    monkeypatch.setattr(image_limits, "MAX_PIXELS", 1_000_000)
    jpeg, png = list(ImageSource(large, short_side=288))
    for frame, name in ((jpeg, "f.jpg"), (png, "f.png")):
        assert frame.image is None and frame.error == f"{name}: image of 2560x1440 = 3.7 MP is above the limit of 1.0 MP (UNIFIED_NET_MAX_PIXELS); not decoded"


def _results(folder, out, repo_root):
    model = repo_root / "unified_net" / "weights" / "unified.safetensors"
    assert main(["infer", str(folder), "--model", str(model), "--jsonl", str(out), "--no-progress"]) == 0
    return [json.loads(line) for line in out.read_text().splitlines() if '"f.jpg"' in line][0]


def test_results_of_a_reduced_decode_are_in_the_original_pixels(large_and_small, tmp_path, repo_root):
    small, large = large_and_small
    a = _results(small, tmp_path / "small.jsonl", repo_root)
    b = _results(large, tmp_path / "large.jsonl", repo_root)
    assert (b["width"], b["height"]) == (2560, 1440)
    sure = [d for d in a["detections"] if d["score"] > 0.5]
    assert sure, "the shipped model finds the ball and the robot of frame0256.jpg"
    for d in sure:  # the same objects, at 4x the coordinates (the inputs differ only by JPEG re-encoding)
        near = [e for e in b["detections"] if e["class"] == d["class"] and np.hypot(e["x"] / 4 - d["x"], e["y"] / 4 - d["y"]) < 3.0]
        assert near and abs(near[0]["score"] - d["score"]) < 0.15, (d, b["detections"])
