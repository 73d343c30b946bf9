"""Data that cannot be right is a bad record (counted against data.max_bad_fraction and listed
by file), not a negative; images above the pixel limit are refused from their header before
decoding. Real files throughout: PNG images and masks written with OpenCV, VOC XML, YOLO
labels, COCO JSON, the real loaders and the real `infer` command."""

from __future__ import annotations

import json

import cv2
import numpy as np
import pytest

from unified_net.cli.main import main
from unified_net.core.config import SourceConfig
from unified_net.data.sources import DataError, load_source
from unified_net.io.image_limits import MAX_PIXELS


def scene(h: int = 120, w: int = 160) -> np.ndarray:
    """A real picture to write as PNG: green carpet with a white line."""
    image = np.zeros((h, w, 3), np.uint8)
    image[:] = (40, 140, 40)
    image[h // 2 - 2 : h // 2 + 2] = 255
    return image


def load(kind: str, path, fraction: float = 0.05, **options):
    return load_source(SourceConfig(kind=kind, path=str(path), options=options), progress=False, max_bad_fraction=fraction)


VOC = "<annotation><object><name>ball</name><bndbox><xmin>{}</xmin><ymin>{}</ymin><xmax>{}</xmax><ymax>{}</ymax></bndbox></object></annotation>"


@pytest.mark.parametrize("box,problem", [
    (("nan", 10, 30, 40), "is not finite"),
    ((10, 10, "inf", 40), "is not finite"),
    ((30, 10, 10, 40), "is inverted or empty"),
    ((500, 500, 600, 600), "lies outside the 160x120 image"),
])
def test_voc_boxes_that_cannot_be_right_are_bad_records(tmp_path, box, problem):
    for name in ("good", "bad"):
        cv2.imwrite(str(tmp_path / f"{name}.png"), scene())
    (tmp_path / "good.xml").write_text(VOC.format(10, 10, 30, 40))
    (tmp_path / "bad.xml").write_text(VOC.format(*box))
    samples = load("voc", tmp_path, fraction=0.5)
    assert [s.image_id for s in samples] == ["good.png"]
    assert len(samples.skipped) == 1 and samples.skipped[0].startswith(f"{tmp_path / 'bad.xml'}: box ") and problem in samples.skipped[0]
    with pytest.raises(DataError, match=r"1 of 2 samples are bad"):
        load("voc", tmp_path)


def test_images_without_xml_that_are_left_out_are_counted_and_named(tmp_path, caplog):
    for name in ("a", "b", "c"):
        cv2.imwrite(str(tmp_path / f"{name}.png"), scene())
    (tmp_path / "a.xml").write_text(VOC.format(10, 10, 30, 40))
    with caplog.at_level("WARNING"):
        samples = load("voc", tmp_path)
    assert [s.image_id for s in samples] == ["a.png"]
    assert f"{tmp_path}: 2 of 3 images have no XML and are left out (e.g. b.png" in caplog.text


def test_a_folder_whose_only_xml_is_broken_names_that_file(tmp_path):
    cv2.imwrite(str(tmp_path / "a.png"), scene())
    (tmp_path / "a.xml").write_text(VOC.format(10, 10, 30, 40)[:-len("</annotation>")])  # cut off
    with pytest.raises(DataError, match=rf"no readable XML names an object; 1 unreadable, e.g. {tmp_path / 'a.xml'}: not valid XML"):
        load("voc", tmp_path)


@pytest.mark.parametrize("line,problem", [
    ("0 nan 0.5 0.1 0.1", "is not finite"),
    ("0 3.0 3.0 0.1 0.1", "lies outside the 160x120 image"),
    ("0 0.5 0.5 -0.1 0.1", "is inverted or empty"),
])
def test_yolo_boxes_that_cannot_be_right_are_bad_records(tmp_path, line, problem):
    (tmp_path / "images").mkdir()
    (tmp_path / "labels").mkdir()
    (tmp_path / "data.names").write_text("ball\n")
    for name in ("good", "bad"):
        cv2.imwrite(str(tmp_path / "images" / f"{name}.png"), scene())
    (tmp_path / "labels" / "good.txt").write_text("0 0.5 0.5 0.1 0.1\n")
    (tmp_path / "labels" / "bad.txt").write_text(f"0 0.2 0.2 0.1 0.1\n{line}\n")
    samples = load("yolo", tmp_path, fraction=0.5)
    assert [s.image_id for s in samples] == ["images/good.png"]
    assert samples.skipped[0].startswith(f"{tmp_path / 'labels' / 'bad.txt'}:2: box ") and problem in samples.skipped[0]


def test_a_mask_of_another_shape_is_a_bad_record_not_stretched(tmp_path):
    for folder in ("image", "target"):
        (tmp_path / folder).mkdir()
    for name in ("good", "tiny", "half"):
        cv2.imwrite(str(tmp_path / "image" / f"{name}.png"), scene(480, 620))
    cv2.imwrite(str(tmp_path / "target" / "good.png"), np.zeros((480, 620), np.uint8))
    cv2.imwrite(str(tmp_path / "target" / "tiny.png"), np.zeros((10, 10), np.uint8))
    cv2.imwrite(str(tmp_path / "target" / "half.png"), np.zeros((240, 310), np.uint8))  # the same picture at half size
    samples = load("seg_masks", tmp_path, fraction=0.5, encoding="index")
    assert sorted(s.image_id for s in samples) == ["image/good.png", "image/half.png"]
    assert all(s.labels["segmentation"].values.shape == (480, 620) for s in samples)
    assert samples.skipped == [f"{tmp_path / 'target' / 'tiny.png'}: mask is 10x10, the image 620x480: not the same picture"]


def test_nan_keypoints_are_a_bad_record(tmp_path):
    (tmp_path / "images").mkdir()
    images, anns = [], []
    for i, name in enumerate(("a.png", "b.png"), 1):
        cv2.imwrite(str(tmp_path / "images" / name), scene())
        images.append({"id": i, "file_name": name, "width": 160, "height": 120})
        kps = [10, 10, 2] * 6
        if name == "b.png":
            kps[3] = float("nan")
        anns.append({"id": i, "image_id": i, "category_id": 1, "keypoints": kps, "num_keypoints": 6})
    cat = {"id": 1, "name": "robot", "keypoints": ["head", "trunk", "right_hand", "left_hand", "right_foot", "left_foot"]}
    ann_path = tmp_path / "ann.json"
    ann_path.write_text(json.dumps({"images": images, "annotations": anns, "categories": [cat]}))  # NaN as JSON's NaN
    samples = load("coco_keypoints", ann_path, fraction=0.5)
    assert [s.image_id for s in samples] == ["a.png"]
    assert samples.skipped == [f"{ann_path} image b.png: annotation 2 has non-finite keypoint values"]


@pytest.fixture(scope="module")
def huge_png(tmp_path_factory):
    """A real PNG of 8000x7000 (56 MP, above the 50 MP limit): a few kB on disk."""
    folder = tmp_path_factory.mktemp("huge")
    assert 8000 * 7000 > MAX_PIXELS
    cv2.imwrite(str(folder / "huge.png"), np.zeros((7000, 8000), np.uint8))
    cv2.imwrite(str(folder / "small.png"), scene())
    return folder


def test_an_image_above_the_pixel_limit_is_refused_before_decoding(huge_png):
    samples = load("images", huge_png, fraction=0.5)
    assert [s.image_id for s in samples] == ["small.png"]
    assert samples.skipped == [f"{huge_png / 'huge.png'}: image of 8000x7000 = 56 MP is above the limit of 50 MP (UNIFIED_NET_MAX_PIXELS); not decoded"]


def test_infer_skips_huge_and_strip_images_and_a_folder_named_like_an_image(huge_png, tmp_path, repo_root, capsys):
    import shutil

    folder = tmp_path / "frames"
    shutil.copytree(huge_png, folder)
    cv2.imwrite(str(folder / "strip.png"), scene(10, 1000))  # scaled to the short side: a 192x19200 input
    (folder / "x.jpg").mkdir()  # a directory with an image name: not a frame
    jsonl = tmp_path / "out.jsonl"
    assert main(["infer", str(folder), "--model", str(repo_root / "unified_net" / "weights" / "unified.safetensors"), "--jsonl", str(jsonl), "--no-progress"]) == 0
    err = capsys.readouterr().err
    assert "frames read 3, decoded 2, processed 1" in err
    assert "skipped 1: image of 1000x10: sides more than 8:1 apart; not a camera frame" in err
    assert "skipped 1: huge.png: image of 8000x7000 = 56 MP is above the limit of 50 MP (UNIFIED_NET_MAX_PIXELS); not decoded" in err
    assert len(jsonl.read_text().splitlines()) == 1
