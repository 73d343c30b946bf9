"""Dataset loaders on the real data in ../shared/data: counts, label placement, splits, bad input."""

from __future__ import annotations

import json
import shutil
import xml.etree.ElementTree as ET
from collections import Counter
from pathlib import Path

import cv2
import numpy as np
import pytest

from unified_net.core.config import SourceConfig
from unified_net.core.vocab import SEG_IGNORE, SEGMENTATION_CLASSES
from unified_net.data.sources import LOADERS, DataError, DataNotFoundError, load_source

FIELD, LINES, BACKGROUND = (SEGMENTATION_CLASSES.index(n) for n in ("field", "lines", "background"))
MSL_MAP = {"ball": "ball", "goal post": "goalpost", "obstacle": "robot"}


def load(kind: str, path: Path, **kw):
    return load_source(SourceConfig(kind=kind, path=str(path), **kw), progress=False)


@pytest.fixture(scope="module")
def hrp(shared_data):
    ann = shared_data / "hrp" / "robot_keypoints_train.json"
    return ann, json.loads(ann.read_text()), load("coco_keypoints", ann)


def test_hrp_counts(hrp):
    _, raw, samples = hrp
    crowd = sum(1 for a in raw["annotations"] if a["iscrowd"])
    assert len(samples) == len(raw["images"]) == 1004
    assert len(raw["annotations"]) == 1797
    assert sum(len(s.labels["keypoints"].xyv) for s in samples) == 1797 - crowd
    assert sum(s.meta["crowd"] for s in samples) == crowd > 0
    for s in samples:
        assert s.labels["keypoints"].xyv.shape[1:] == (6, 3) and not s.labels["boxes"].labelled and "segmentation" not in s.labels
        assert s.image.shape == (480, 640, 3)


def test_hrp_boxes_recomputed_from_keypoints(hrp):
    _, raw, samples = hrp
    by_file = {s.image_id: s for s in samples}
    files = {im["id"]: im["file_name"] for im in raw["images"]}
    ann = next(a for a in raw["annotations"] if not a["iscrowd"] and a["bbox"][2] != a["bbox"][3])
    s = by_file[files[ann["image_id"]]]
    assert s.labels["boxes"].labelled == frozenset()  # without robot_boxes the spans label no class
    x, y, stored_h, stored_w = ann["bbox"]  # HRP stores [x, y, h, w]
    assert [x, y, x + stored_w, y + stored_h] in s.labels["boxes"].xyxy.tolist()


@pytest.mark.filterwarnings("ignore::DeprecationWarning")  # pycocotools under numpy 2
def test_hrp_crowd_masks_land_on_the_right_pixels(hrp):
    from pycocotools.coco import COCO

    ann_path, _, samples = hrp
    coco = COCO(str(ann_path))
    by_file = {s.image_id: s for s in samples}
    checked = 0
    for img_id in {a["image_id"] for a in coco.dataset["annotations"] if a["iscrowd"]}:
        expected = np.zeros((480, 640), np.uint8)
        for a in coco.loadAnns(coco.getAnnIds(imgIds=[img_id], iscrowd=True)):
            expected |= coco.annToMask(a)
        s = by_file[coco.imgs[img_id]["file_name"]]
        np.testing.assert_array_equal(s.valid == 0, expected > 0)
        checked += 1
    assert checked > 0
    assert all(s.valid is None for s in samples if s.meta["crowd"] == 0)


def test_hrp_split_by_video(hrp):
    ann, raw, samples = hrp
    train = load("coco_keypoints", ann, split="train")
    val = load("coco_keypoints", ann, split="val")
    assert len(train) + len(val) == len(samples)
    assert not {s.group for s in train} & {s.group for s in val}
    videos = {im["youtube_url"].split("?")[0] for im in raw["images"] if "youtube_url" in im}
    assert {s.group for s in samples} >= videos
    assert all("?t=" not in s.group for s in samples)
    assert 0.03 < len({s.group for s in val}) / len({s.group for s in samples}) < 0.5


def test_yoeo_list_file_and_masks(shared_data):
    root = shared_data / "yoeo_custom"
    samples = load("yolo", root / "train.txt")
    assert len(samples) == 2
    for s in samples:
        lines = (root / "labels" / (Path(s.image_id).stem + ".txt")).read_text().split()
        assert len(s.labels["boxes"].xyxy) == len(lines) // 5
        assert s.labels["boxes"].labelled == frozenset({"ball", "goalpost", "robot"})
        raw = cv2.imread(str(root / "yoeo_segmentations" / (Path(s.image_id).stem + ".png")))[..., 0]
        assert s.labels["segmentation"].values.shape == s.image.shape[:2]
        # YOEO: 0 background, 1 lines, 2 field -> vocab order background, field, lines.
        assert (s.labels["segmentation"].values == LINES).sum() == (raw == 1).sum() > 0
        assert (s.labels["segmentation"].values == FIELD).sum() == (raw == 2).sum() > 0
        first = lines[:5]
        h, w = s.image.shape[:2]
        cx, cy = float(first[1]) * w, float(first[2]) * h
        box = s.labels["boxes"].xyxy[0]
        assert abs((box[0] + box[2]) / 2 - cx) < 1 and abs((box[1] + box[3]) / 2 - cy) < 1


def test_msl_class_map_and_groups(shared_data):
    root = shared_data / "msl"
    samples = load("yolo", root, options={"class_map": MSL_MAP})
    assert len(samples) == 133
    raw = Counter(line.split()[0] for p in root.rglob("*.txt") for line in p.read_text().splitlines() if line.strip())
    got = Counter(c for s in samples for c in s.labels["boxes"].classes)
    # names the map does not mention stay as they are (a task that does not read them ignores them)
    assert got == {"ball": raw["0"], "robot": raw["1"], "goalpost": raw["4"], "human": raw["2"], "parking": raw["3"]}
    assert all(s.labels["boxes"].labelled == frozenset(MSL_MAP.values()) | {"human", "parking"} for s in samples)
    for s in samples:
        assert s.group == str(Path(s.image_id).parent) and s.group.count("/") == 1
        assert s.image.shape == (800, 608, 3)


def test_voc_bonn_ball_robot(shared_data):
    folder = shared_data / "bonn_ball_robot" / "train"
    samples = load("voc", folder, options={"missing_xml": "negative_all"})
    without_xml = [p for p in folder.glob("*.jpg") if not p.with_suffix(".xml").exists()]
    assert len(samples) == 250
    negatives = [s for s in samples if len(s.labels["boxes"].xyxy) == 0]
    assert len(negatives) >= len(without_xml) > 0
    assert all(s.labels["boxes"].labelled == frozenset({"ball", "robot"}) for s in samples)
    s = next(s for s in samples if s.image_id == "00001.jpg")
    objs = ET.parse(folder / "00001.xml").getroot().findall("object")
    expected = sorted([float(o.find("bndbox").findtext(k)) for k in ("xmin", "ymin", "xmax", "ymax")] for o in objs)
    assert sorted(s.labels["boxes"].xyxy.tolist()) == expected
    groups = Counter(s.group for s in samples)
    assert len(groups) == 10 and set(groups.values()) == {25}
    assert len(load("voc", folder, options={"missing_xml": "skip"})) == 250 - len(without_xml)


def test_voc_bonn_ball_negatives_only_for_the_ball(shared_data):
    folder = shared_data / "bonn_ball" / "train"
    samples = load("voc", folder, options={"missing_xml": "negative_ball"})
    assert len(samples) == 260
    assert all(s.labels["boxes"].labelled == frozenset({"ball"}) for s in samples)
    assert sum(len(s.labels["boxes"].xyxy) == 0 for s in samples) == 64
    assert {s.group for s in samples} == {n for p in folder.glob("*.jpg") for n in [p.stem[p.stem.index("imageset_"):]]}


def test_bonn_ball_frames_without_xml_are_read_from_the_hand_labels(shared_data, repo_root):
    """configs/unified.yaml reads bonn_ball's XML frames (missing_xml: skip) and its frames
    without an XML from configs/labels/bonn_ball_noxml_*.yaml (most of them show a ball): each
    frame of an image set once, in the split of its image set; only the two ambiguous frames left out."""
    from unified_net.core.config import load_config
    from unified_net.evaluation.run import load_samples

    cfg = load_config(repo_root / "configs" / "unified.yaml")
    seen: dict[str, str] = {}
    for split in ("train", "val"):
        for src in getattr(cfg.data, split):
            if src.name in ("bonn_ball", "bonn_ball_noxml"):
                for s in load_samples([src], progress=False):
                    name = Path(s.image_id).name
                    assert name not in seen, f"{name} read twice ({seen[name]}, {split})"
                    seen[name] = split
                    assert s.labels["boxes"].labelled == frozenset({"ball"})
                    assert (split == "val") == name.endswith("imageset_431.jpg"), name
    folder = shared_data / "bonn_ball" / "train"
    assert set(seen) == {p.name for p in folder.glob("*.jpg")} - {"frame0184_imageset_430.jpg", "frame1096_imageset_430.jpg"}
    noxml = {n for n in seen if not (folder / n).with_suffix(".xml").exists()}
    assert len(noxml) == 62


def test_seg_masks_bonn_colours(shared_data):
    root = shared_data / "bonn_seg"
    samples = load("seg_masks", root, limit=5)
    assert len(samples) == 5 and len(load("seg_masks", root)) == 84
    for s in samples:
        raw = cv2.imread(str(root / "target" / (Path(s.image_id).stem + ".png")))
        assert "boxes" not in s.labels and "keypoints" not in s.labels
        assert (s.labels["segmentation"].values == LINES).sum() == (raw == (0, 128, 0)).all(axis=2).sum() > 0
        assert (s.labels["segmentation"].values == FIELD).sum() == (raw == (0, 128, 128)).all(axis=2).sum() > 0
        assert set(np.unique(s.labels["segmentation"].values)) <= {BACKGROUND, FIELD, LINES}


def test_seg_masks_mixed_encodings_and_sizes(shared_data):
    root = shared_data / "bonn_seg_extra"
    samples = load("seg_masks", root)
    masks = sorted(root.glob("*/output/*.png"))
    assert len(samples) == len(masks) == 13
    resized = 0
    for s in samples:
        assert s.labels["segmentation"].values.shape == s.image.shape[:2]
        mask_path = root / s.image_id.replace("/input/", "/output/")
        raw = cv2.imread(str(mask_path.with_suffix(".png")), cv2.IMREAD_UNCHANGED)
        resized += raw.shape[:2] != s.image.shape[:2]
        if raw.ndim == 2:  # index mask: 0 background, 1 ball (-> field), 2 lines, 3 field
            assert (s.labels["segmentation"].values == LINES).sum() == (raw == 2).sum()
            assert (s.labels["segmentation"].values == FIELD).sum() == ((raw == 1) | (raw == 3)).sum()
        assert (s.labels["segmentation"].values != SEG_IGNORE).all()
    assert resized >= 1


def test_images_folder_has_no_labels(shared_data):
    samples = load("images", shared_data / "frames")
    assert len(samples) == 9
    assert {s.image.shape[:2] for s in samples} == {(360, 640), (600, 800)}
    assert all(not s.labels for s in samples)


def test_unknown_kind_and_option_are_clear_errors(shared_data):
    with pytest.raises(DataError, match="known kinds: .*coco_keypoints"):
        load("cocoo", shared_data / "hrp")
    with pytest.raises(DataError, match="missing_xmll: unknown option"):
        load("voc", shared_data / "bonn_ball" / "train", options={"missing_xmll": "skip"})
    with pytest.raises(DataError, match=r"class_map names \['football'\], not in"):
        load("yolo", shared_data / "msl", options={"class_map": {"football": "ball"}})
    with pytest.raises(DataNotFoundError, match="not found"):
        load("images", shared_data / "no_such_folder")
    assert "synthetic" in LOADERS


def test_invalid_options_list_one_line_each(shared_data):
    # The pydantic error lines come from config.validation_lines; this source message keeps
    # its own header, "unknown option" and pydantic's "Value error, " text.
    with pytest.raises(DataError) as err:
        load("yolo", shared_data / "msl", options={"class_mapp": {}, "class_map": {"ball": 7}})
    assert str(err.value).split("\n")[1:] == [
        "  options.class_map.ball: Input should be a valid string",
        "  options.class_mapp: unknown option (check the spelling)",
    ]
    assert str(err.value).split("\n")[0].endswith("msl: invalid options")


def test_bad_images_are_skipped_counted_and_stop_above_the_share(shared_data, tmp_path):
    frames = sorted((shared_data / "frames").glob("*.jpg"))
    for p in frames:
        shutil.copy(p, tmp_path / p.name)
    (tmp_path / "broken.jpg").write_bytes(b"not a jpeg at all")
    samples = load_source(SourceConfig(kind="images", path=str(tmp_path)), progress=False, max_bad_fraction=0.3)
    assert len(samples) == len(frames)
    assert len(samples.skipped) == 1 and "broken.jpg" in samples.skipped[0]
    with pytest.raises(DataError, match="broken.jpg"):
        load_source(SourceConfig(kind="images", path=str(tmp_path)), progress=False, max_bad_fraction=0.05)


def test_voc_annotation_naming_problems(shared_data, tmp_path):
    src = shared_data / "bonn_ball_robot" / "train"
    for stem in ("00001", "00002"):
        shutil.copy(src / f"{stem}.jpg", tmp_path / f"{stem}.jpg")
        shutil.copy(src / f"{stem}.xml", tmp_path / f"{stem}.xml")
    (tmp_path / "00002.xml").write_text("<annotation><object><name>ball</name></object>")
    with pytest.raises(DataError, match="00002.xml: not valid XML"):
        load("voc", tmp_path)
    (tmp_path / "00002.xml").unlink()
    assert len(load("voc", tmp_path)) == 1


def test_empty_coco_file_is_a_clear_error(tmp_path):
    ann = tmp_path / "empty.json"
    (tmp_path / "images").mkdir()
    ann.write_text(json.dumps({"images": [], "annotations": []}))
    with pytest.raises(DataError, match="empty.json: the annotation file lists no images"):
        load("coco_keypoints", ann)
    ann.write_text("{")
    with pytest.raises(DataError, match="not valid JSON"):
        load("coco_keypoints", ann)


@pytest.fixture(scope="module")
def torso21_raw(shared_data):
    import yaml

    path = shared_data / "torso21" / "reality_test_annotations.yaml"
    with path.open() as f:
        return path, yaml.load(f, Loader=getattr(yaml, "CSafeLoader", yaml.SafeLoader))["images"]


def test_torso21_statistics_match_the_raw_yaml(torso21_raw):
    from unified_net.data.sources.torso21 import load_torso21_annotations, torso21_statistics

    path, raw = torso21_raw
    stats = torso21_statistics(load_torso21_annotations(path))
    assert stats["images"] == len(raw) == 1570
    for cls in ("ball", "robot", "goalpost"):
        entries = [a for im in raw.values() for a in im["annotations"] if a["type"] == cls]
        shown = [a for a in entries if a["in_image"]]
        absent_images = sum(1 for im in raw.values() if not any(a["type"] == cls and a["in_image"] for a in im["annotations"]) and any(a["type"] == cls for a in im["annotations"]))
        assert stats[cls]["in_image"] == len(shown) > 0
        assert stats[cls]["images_absent"] == absent_images > 0
        assert stats[cls]["blurred"] == sum(bool(a["blurred"]) for a in shown)
        assert stats[cls]["concealed"] == sum(bool(a["concealed"]) for a in shown)


def test_torso21_boxes_and_loader_with_images(torso21_raw, tmp_path):
    import yaml

    from unified_net.data.augment import fit_sample

    path, raw = torso21_raw
    # The images are not shipped: blank stand-ins of the stated sizes let the loader run on
    # the real annotations of a few images with balls, robots and goal posts.
    names = [n for n, im in raw.items() if {a["type"] for a in im["annotations"] if a["in_image"]} >= {"ball", "robot", "goalpost"}][:3]
    names.append(next(n for n, im in raw.items() if not any(a["in_image"] for a in im["annotations"] if a["type"] == "ball")))
    (tmp_path / "ann.yaml").write_text(yaml.safe_dump({"images": {n: raw[n] for n in names}}))
    for n in names:
        cv2.imwrite(str(tmp_path / n), np.zeros((raw[n]["height"], raw[n]["width"], 3), np.uint8))
    samples = load("torso21", tmp_path / "ann.yaml", images=str(tmp_path))
    assert [s.image_id for s in samples] == sorted(names)
    for s in samples:
        anns = [a for a in raw[s.image_id]["annotations"] if a["type"] in ("ball", "robot", "goalpost")]
        assert s.labels["boxes"].labelled == {a["type"] for a in anns}
        assert Counter(s.labels["boxes"].classes) == Counter(a["type"] for a in anns if a["in_image"])
        assert s.labels["boxes"].attrs["blurred"] == tuple(bool(a["blurred"]) for a in anns if a["in_image"])
        for box, a in zip(s.labels["boxes"].xyxy, [a for a in anns if a["in_image"]]):
            pts = np.asarray(a["vector"], np.float32)
            if a["type"] == "goalpost":  # the box's bottom centre is the post's foot
                foot = pts[np.argsort(pts[:, 1])[-2:]].mean(axis=0)
                assert abs((box[0] + box[2]) / 2 - foot[0]) < 1e-3 and box[3] == pts[:, 1].max()
            else:
                np.testing.assert_allclose(box, [*pts.min(0), *pts.max(0)])
        fitted = fit_sample(s, (384, 384))
        assert len(fitted.labels["boxes"].attrs["concealed"]) == len(fitted.labels["boxes"].xyxy) == len(s.labels["boxes"].xyxy)
        assert s.group == s.image_id.split("-")[0]
    ball_free = next(s for s in samples if s.image_id == names[-1])
    assert "ball" in ball_free.labels["boxes"].labelled and "ball" not in ball_free.labels["boxes"].classes


def test_hand_labelled_boxes(shared_data, repo_root):
    """The hand-labelled files in configs/labels (TORSO-21 format) load on the real images:
    bonn_seg_val_boxes labels exactly bonn_seg's validation images, bonn_seg_train_boxes only
    training images recorded in another minute than any of them (no near-duplicate validated
    on), frames_boxes the 9 frames, hrp_{train,val}_boxes only HumanoidRobotPose training
    (validation) videos, balls and posts; every box lies inside its image."""
    def labelled(name: str, images: Path):
        return load("torso21", repo_root / "configs" / "labels" / f"{name}.yaml", images=str(images))

    def minute(name: str) -> str:  # 2019-07-05-01-22 of 2019-07-05-01-22-38-816.jpg
        return name[:16]

    val, train = (labelled(f"bonn_seg_{split}_boxes", shared_data / "bonn_seg" / "image") for split in ("val", "train"))
    val_images = sorted(Path(s.image_id).name for s in load("seg_masks", shared_data / "bonn_seg", split="val"))
    assert sorted(s.image_id for s in val) == val_images
    assert not {minute(s.image_id) for s in train} & {minute(n) for n in val_images}
    assert Counter(c for s in val for c in s.labels["boxes"].classes) == {"ball": 7, "goalpost": 8, "robot": 4}
    assert Counter(c for s in train for c in s.labels["boxes"].classes) == {"ball": 53, "goalpost": 29, "robot": 21}
    frames = labelled("frames_boxes", shared_data / "frames")
    hrp, hrp_labelled_val = (labelled(f"hrp_{split}_boxes", shared_data / "hrp" / "images") for split in ("train", "val"))
    hrp_val = {s.image_id for s in load("coco_keypoints", shared_data / "hrp" / "robot_keypoints_train.json", split="val")}
    assert not {s.image_id for s in hrp} & hrp_val  # training videos only
    assert {s.image_id for s in hrp_labelled_val} <= hrp_val
    assert Counter(c for s in hrp for c in s.labels["boxes"].classes) == {"ball": 70, "goalpost": 53}
    assert Counter(c for s in hrp_labelled_val for c in s.labels["boxes"].classes) == {"ball": 14, "goalpost": 8}
    assert all(s.labels["boxes"].labelled <= {"ball", "goalpost"} for s in [*hrp, *hrp_labelled_val])
    assert len(frames) == 9 and Counter(c for s in frames for c in s.labels["boxes"].classes) == {"ball": 9, "goalpost": 10, "robot": 14}
    for s in [*val, *train, *frames, *hrp, *hrp_labelled_val]:
        assert set(s.labels["boxes"].classes) <= s.labels["boxes"].labelled
        assert (s.labels["boxes"].xyxy[:, :2] >= 0).all() and (s.labels["boxes"].xyxy[:, 2] <= s.width).all() and (s.labels["boxes"].xyxy[:, 3] <= s.height).all()


def test_malformed_yolo_label_names_file_and_line(shared_data, tmp_path):
    shutil.copytree(shared_data / "yoeo_custom", tmp_path / "yoeo", ignore=shutil.ignore_patterns("yoeo_segmentations"))
    label = next((tmp_path / "yoeo" / "labels").glob("*.txt"))
    label.write_text(label.read_text() + "2 0.5 oops 0.1 0.1\n")
    with pytest.raises(DataError, match=rf"{label.name}:\d+: expected 'class cx cy w h'"):
        load("yolo", tmp_path / "yoeo")
    label.unlink()  # no label file: a negative for every mapped class, not an error
    samples = load("yolo", tmp_path / "yoeo")
    assert sorted(len(s.labels["boxes"].xyxy) for s in samples)[0] == 0 and all("segmentation" not in s.labels for s in samples)


def test_yolo_classes_no_task_reads_are_kept_and_named_not_dropped_silently(shared_data):
    """MSL names ball, obstacle, human, parking, goal post: without a class_map every name is
    kept as it is; the configured tasks' check names the boxes no task reads, per class."""
    from tasks.base import describe_unread, unread_labels
    from unified_net.core.registry import build_task

    root = shared_data / "msl"
    raw = Counter(line.split()[0] for p in root.rglob("*.txt") for line in p.read_text().splitlines() if line.strip())
    samples = load("yolo", root)
    assert Counter(c for s in samples for c in s.labels["boxes"].classes) == {"ball": raw["0"], "obstacle": raw["1"], "human": raw["2"], "parking": raw["3"], "goal post": raw["4"]}
    tasks = [build_task("ball_goal", {}), build_task("field_lines", {})]
    unread = unread_labels(samples, tasks)
    assert unread == {("boxes", "obstacle"): raw["1"], ("boxes", "human"): raw["2"], ("boxes", "parking"): raw["3"], ("boxes", "goal post"): raw["4"]}
    line = describe_unread("msl", unread)
    assert line.startswith("source msl: no configured task reads") and f"boxes class 'human' ({raw['2']})" in line
    mapped = load("yolo", root, options={"class_map": {**MSL_MAP, "human": None, "parking": None}})  # every name mapped or dropped on purpose
    assert not unread_labels(mapped, tasks)
    # a label no task reads at all is counted per sample
    assert unread_labels(mapped, [build_task("field_lines", {})]) == {("boxes", None): len(mapped)}
