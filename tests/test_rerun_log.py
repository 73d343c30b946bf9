"""The rerun logger writes a real .rrd that rerun's own reader (rerun.chunk.RrdReader and
the bundled `rerun rrd verify`) reads back with the entities, rows and positions of the
Frames given to it."""

from __future__ import annotations

import shutil
import subprocess
from collections import defaultdict
from pathlib import Path

import cv2
import numpy as np
import pytest
import rerun.chunk as rrc

from unified_net.core.results import Detection, Detections, Frame, RobotPose, RobotPoses, Segmentation
from unified_net.io.image_sources import SourceFrame
from unified_net.io.rerun_log import RerunLogger, topic_root

T0 = 1_700_000_000_000_000_000
TOPIC = "/head_cam/image/compressed"
ROOT = topic_root(TOPIC)


def read_rrd(path: Path, timeline: str = "frame") -> tuple[dict[str, list[dict]], dict[str, list[dict]]]:
    """.rrd -> (temporal rows per entity sorted by `timeline`, static rows per entity)."""
    temporal: dict[str, list[dict]] = defaultdict(list)
    static: dict[str, list[dict]] = defaultdict(list)
    for chunk in rrc.RrdReader(path).stream():
        batch = chunk.to_record_batch()
        cols = {n: batch.column(n) for n in batch.schema.names if n != "rerun.controls.RowId"}
        for i in range(chunk.num_rows):
            row = {}
            for name, col in cols.items():
                value = col[i]
                # Timestamps as integer ns: pyarrow cannot turn ns into datetime losslessly.
                row[name] = value.value if name in ("capture_time", "log_time") else value.as_py()
            (static if chunk.is_static else temporal)[chunk.entity_path].append(row)
    for rows in temporal.values():
        rows.sort(key=lambda r: r[timeline])
    return temporal, static


def robot(xs: list[float], y: float, missing: int | None = None) -> RobotPose:
    kps = np.zeros((6, 3), np.float32)
    kps[:, 0], kps[:, 1], kps[:, 2] = xs, y, 0.9
    if missing is not None:
        kps[missing] = 0
    return RobotPose(kps, 0.8)


@pytest.fixture(scope="module")
def logged(tmp_path_factory, shared_data):
    """Three camera frames with different overlays plus one raw frame on a second topic."""
    jpgs = sorted((shared_data / "frames").glob("*.jpg"))[:3]
    path = tmp_path_factory.mktemp("rrd") / "log.rrd"
    sources, frames = [], []
    for i, jpg in enumerate(jpgs):
        data = jpg.read_bytes()
        image = cv2.imdecode(np.frombuffer(data, np.uint8), cv2.IMREAD_COLOR)
        sources.append(SourceFrame(i, TOPIC, f"{TOPIC}#{i}", T0 + i * 33_000_000, T0 + i * 33_000_000 + 7, image, data, "image/jpeg"))
    h, w = sources[0].image.shape[:2]
    seg = np.zeros((h, w), np.uint8)
    seg[h // 2 :] = 1
    seg[h // 2 : h // 2 + 4] = 2
    boundary = np.array([[0, h / 2], [w - 1, h / 2 - 10]], np.float32)
    dets = Detections((Detection("ball", 0.91, 100.5, 200.25, (90, 190, 111, 210.5)), Detection("robot", 0.7, 300, 340, (280, 200, 320, 340))))
    robots = RobotPoses((robot([10, 20, 30, 40, 50, 60], 100), robot([110, 120, 130, 140, 150, 160], 50, missing=3)))
    frames.append(Frame(w, h, {"ball_goal": dets, "robot_pose": robots, "field_lines": Segmentation(seg, boundary)}))
    frames.append(Frame(w, h, {"ball_goal": Detections((Detection("goalpost", 0.5, 400, 300),)), "robot_pose": RobotPoses((robot([1, 2, 3, 4, 5, 6], 7),))}))
    frames.append(Frame(w, h, {"ball_goal": Detections(), "robot_pose": RobotPoses()}))  # nothing found
    raw = SourceFrame(0, "/side_cam", "/side_cam#0", T0, T0, np.full((48, 64, 3), 77, np.uint8))
    with RerunLogger(path, [TOPIC]) as logger:
        for s, f in zip(sources, frames):
            logger.log(s, f, {"decode": 1.5 + s.index, "network": 20.0})
        logger.log(raw, Frame(64, 48), {"decode": 0.1, "network": 20.0})
    return path, sources, frames


def test_entities_and_row_counts(logged):
    path, _, _ = logged
    temporal, static = read_rrd(path)
    per_frame = ["image", "ball_goal", "robot_pose"]
    for name in per_frame:
        assert len(temporal[f"{ROOT}/{name}"]) == 3, name
    # Optional overlays: logged where present, cleared once when they disappear.
    assert len(temporal[f"{ROOT}/ball_goal/boxes"]) == 2
    assert len(temporal[f"{ROOT}/field_lines"]) == 2
    # a task without a result in a frame is cleared with its children (one recursive Clear)
    assert len(temporal[f"{ROOT}/field_lines/boundary"]) == 1
    assert temporal[f"{ROOT}/field_lines"][1].get("Clear:is_recursive") == [True], temporal[f"{ROOT}/field_lines"][1]
    assert len(temporal[f"{ROOT}/robot_pose"]) == 3  # every frame: all its robots in one row
    assert len(temporal["/side_cam/image"]) == 1
    for stage in ("decode", "network", "log"):
        assert len(temporal[f"/timing/{stage}"]) == 4
    assert sorted(r["Scalars:scalars"][0] for r in temporal["/timing/decode"]) == pytest.approx([0.1, 1.5, 2.5, 3.5])
    assert {f"{ROOT}/ball_goal", f"{ROOT}/robot_pose", f"{ROOT}/field_lines"} <= set(static)
    assert rrc.RrdReader(path).blueprints(), "the default blueprint is stored in the file"


def test_images_are_the_cameras_own_bytes(logged):
    path, sources, _ = logged
    temporal, _ = read_rrd(path)
    rows = temporal[f"{ROOT}/image"]
    assert [bytes(r["EncodedImage:blob"][0]) for r in rows] == [s.encoded for s in sources]
    assert [r["EncodedImage:media_type"] for r in rows] == [["image/jpeg"]] * 3
    assert [r["capture_time"] for r in rows] == [s.stamp_ns for s in sources]
    assert [r["frame"] for r in rows] == [0, 1, 2]
    raw = temporal["/side_cam/image"][0]
    assert "Image:buffer" in raw and len(raw["Image:buffer"][0]) == 48 * 64 * 3


def test_detections_poses_and_segmentation_sit_where_the_frames_put_them(logged):
    path, _, frames = logged
    temporal, static = read_rrd(path)
    points = temporal[f"{ROOT}/ball_goal"]
    for row, frame in zip(points, frames):
        got = np.array(row["Points2D:positions"] or np.zeros((0, 2)), np.float32).reshape(-1, 2)
        want = np.array([[d.x, d.y] for d in frame.detections], np.float32).reshape(-1, 2)
        assert np.allclose(got, want)
    assert points[0]["Points2D:labels"] == ["ball 0.91", "robot 0.70"]
    assert points[0]["Points2D:class_ids"] == [0, 2] and points[1]["Points2D:class_ids"] == [1]
    boxes = temporal[f"{ROOT}/ball_goal/boxes"][0]
    centers = np.array(boxes["Boxes2D:centers"])
    half = np.array(boxes["Boxes2D:half_sizes"])
    assert np.allclose(centers - half, [[90, 190], [280, 200]]) and np.allclose(centers + half, [[111, 210.5], [320, 340]])
    robots = temporal[f"{ROOT}/robot_pose"]
    # One class id per robot of the frame: the viewer draws one skeleton per class id.
    assert robots[0]["Points2D:class_ids"] == [0] * 6 + [1] * 5
    assert robots[0]["Points2D:keypoint_ids"] == [0, 1, 2, 3, 4, 5] + [0, 1, 2, 4, 5]  # robot 1: left_hand missing
    want = np.concatenate([frames[0].robots[0].keypoints[:, :2], frames[0].robots[1].keypoints[[0, 1, 2, 4, 5], :2]])
    assert np.allclose(robots[0]["Points2D:positions"], want)
    assert robots[1]["Points2D:class_ids"] == [0] * 6 and np.allclose(robots[1]["Points2D:positions"], frames[1].robots[0].keypoints[:, :2])
    assert not robots[2]["Points2D:positions"]  # no robot: an empty row replaces the last frame's
    classes = static[f"{ROOT}/robot_pose"][-1]["AnnotationContext:context"][0]
    assert [c["class_id"] for c in classes][:2] == [0, 1] and len(classes) >= 10
    for c in classes:
        description = c["class_description"]
        assert [k["label"] for k in description["keypoint_annotations"]] == ["head", "trunk", "right_hand", "left_hand", "right_foot", "left_foot"]
        assert [(e["keypoint0"], e["keypoint1"]) for e in description["keypoint_connections"]] == [(1, 0), (1, 2), (1, 3), (1, 4), (1, 5)]
    seg = temporal[f"{ROOT}/field_lines"][0]
    fmt = seg["SegmentationImage:format"][0]
    assert (fmt["width"], fmt["height"]) == (frames[0].width, frames[0].height)
    assert np.array_equal(np.array(seg["SegmentationImage:buffer"][0], np.uint8), frames[0].segmentation.ravel())
    boundary = temporal[f"{ROOT}/field_lines/boundary"][0]
    assert np.allclose(boundary["LineStrips2D:strips"][0], frames[0].field_boundary)
    assert boundary["LineStrips2D:colors"] == [0xFF00FFFF]


def test_rerun_cli_verifies_the_file(logged):
    rerun = shutil.which("rerun") or str(Path(__import__("sys").executable).parent / "rerun")
    if not Path(rerun).exists():
        pytest.skip("the rerun CLI is not installed beside this Python")
    result = subprocess.run([rerun, "rrd", "verify", str(logged[0])], capture_output=True, text=True, timeout=120)
    assert result.returncode == 0, result.stderr


def test_timings_sent_in_batches_keep_one_row_per_frame_and_stage(tmp_path):
    path = tmp_path / "timing.rrd"
    with RerunLogger(path, ["/cam"], timing_batch=4) as logger:
        for i in range(10):  # two full batches and a rest sent at close; frames 3 and 7 have no stamp
            stamp = None if i in (3, 7) else T0 + i * 1000
            source = SourceFrame(i, "/cam", f"/cam#{i}", stamp, stamp, np.zeros((8, 8, 3), np.uint8))
            logger.log(source, Frame(8, 8), {"decode": float(i), "network": 10.0 + i})
    temporal, _ = read_rrd(path)
    for stage in ("decode", "network", "log"):
        assert [r["frame"] for r in temporal[f"/timing/{stage}"]] == list(range(10)), stage
    decode = temporal["/timing/decode"]
    assert [r["Scalars:scalars"][0] for r in decode] == [float(i) for i in range(10)]
    assert [r.get("capture_time") for r in decode] == [None if i in (3, 7) else T0 + i * 1000 for i in range(10)]


def test_more_robots_than_the_legend_extends_it(tmp_path):
    path = tmp_path / "crowd.rrd"
    crowd = tuple(robot([10.0 * i + k for k in range(6)], 20.0 + i) for i in range(12))
    with RerunLogger(path, ["/cam"]) as logger:
        logger.log(SourceFrame(0, "/cam", "/cam#0", T0, T0, np.zeros((8, 8, 3), np.uint8)), Frame(640, 480, {"robot_pose": RobotPoses(crowd)}), {})
    temporal, static = read_rrd(path)
    (row,) = temporal["/cam/robot_pose"]
    assert row["Points2D:class_ids"] == [n for n in range(12) for _ in range(6)]
    assert len(static["/cam/robot_pose"][-1]["AnnotationContext:context"][0]) == 12
