"""Synthetic scenes: camera model against hand computations, determinism, labels consistent
with the pixels, COCO folder round trip, on-the-fly source, match MCAP read back."""

from __future__ import annotations

import base64
import json
import math

import cv2
import numpy as np
import pytest
from mcap.reader import make_reader
from mcap_ros2.decoder import DecoderFactory

from unified_net.cli.main import main as cli_main
from unified_net.core.config import SourceConfig
from unified_net.core.outputs import OutputError
from unified_net.core.vocab import KEYPOINT_NAMES
from unified_net.synth.camera import Camera
from unified_net.synth.dataset import DEFAULT_SCENES, SyntheticSource, load_synthetic, write_dataset
from unified_net.synth.field import SynthError
from unified_net.synth.ground import ground_and_walls
from unified_net.synth.match import GROUND_TRUTH_TOPIC, IMAGE_TOPIC, render_match
from unified_net.synth.objects import Humanoid, box_solids, humanoid_geometry, sample_pose, sample_robot_look
from unified_net.synth.render import MIN_VISIBLE_PIXELS, Frame, render_frame
from unified_net.synth.scenes import bench_synth, render_scene, sample_frame


def test_projection_matches_hand_computation():
    # hfov 90 deg at 640 px: fx = 320; principal point (320, 240); looking along +x.
    cam = Camera(640, 480, math.radians(90), (0.0, 0.0, 1.0), yaw=0.0, pitch=0.0)
    uv, z = cam.project(np.array([[2.0, -0.5, 0.5]]))  # 0.5 m right, 0.5 m below, 2 m ahead
    assert np.allclose(uv, [[320 + 320 * 0.25, 240 + 320 * 0.25]]) and np.isclose(z[0], 2.0)
    # Tilted down by atan(1/2) from 1 m height: the optical axis meets the floor 2 m ahead.
    tilted = Camera(640, 480, math.radians(90), (0.0, 0.0, 1.0), yaw=0.0, pitch=math.atan(0.5))
    assert np.allclose(tilted.project(np.array([[2.0, 0.0, 0.0]]))[0], [[320, 240]])
    # Panned left by 90 deg: looking along +y, the camera's right is +x.
    panned = Camera(640, 480, math.radians(90), (0.0, 0.0, 1.0), yaw=math.pi / 2, pitch=0.0)
    assert np.allclose(panned.project(np.array([[0.5, 3.0, 1.0]]))[0], [[320 + 320 * 0.5 / 3, 240]])
    # Radial distortion: r^2 = 0.125, factor 1 + k1 r^2 = 0.9875.
    bent = Camera(640, 480, math.radians(90), (0.0, 0.0, 1.0), yaw=0.0, pitch=0.0, k1=-0.1)
    assert np.allclose(bent.project(np.array([[2.0, -0.5, 0.5]]))[0], [[320 + 80 * 0.9875, 240 + 80 * 0.9875]])
    assert np.isnan(cam.project(np.array([[-1.0, 0.0, 1.0]]))[0]).all()  # behind the camera


def test_pixel_rays_invert_the_projection_with_distortion():
    cam = Camera(64, 48, math.radians(80), (1.0, -0.5, 0.6), yaw=0.4, pitch=0.5, roll=0.03, k1=-0.15, k2=0.01)
    dx, dy, dz = cam.pixel_rays()
    rows, cols = np.nonzero(dz < -0.05)
    t = -cam.position[2] / dz[rows, cols]
    floor = np.stack([cam.position[0] + t * dx[rows, cols], cam.position[1] + t * dy[rows, cols], np.zeros_like(t)], axis=1)
    uv, _ = cam.project(floor)
    assert np.abs(uv - np.stack([cols + 0.5, rows + 0.5], axis=1)).max() < 1e-3


def _same(a, b) -> bool:
    return (np.array_equal(a.image, b.image) and np.array_equal(a.labels["segmentation"].values, b.labels["segmentation"].values) and np.array_equal(a.labels["boxes"].xyxy, b.labels["boxes"].xyxy)
            and a.labels["boxes"].classes == b.labels["boxes"].classes and np.array_equal(a.labels["keypoints"].xyv, b.labels["keypoints"].xyv))


def test_render_is_deterministic_by_seed():
    a = render_scene(np.random.default_rng(11), 160, 120)
    b = render_scene(np.random.default_rng(11), 160, 120)
    c = render_scene(np.random.default_rng(12), 160, 120)
    assert _same(a, b)
    assert not np.array_equal(a.image, c.image)
    assert a.image.shape == (120, 160, 3) and a.labels["segmentation"].values.shape == (120, 160) and a.labels["keypoints"].xyv.shape[1:] == (6, 3)
    assert a.labels["boxes"].labelled == frozenset({"ball", "goalpost", "robot"}) and a.valid is None
    assert set(np.unique(a.labels["segmentation"].values)) <= {0, 1, 2}


def _quiet(frame: Frame) -> Frame:
    """No blur, noise or shadows, so that a pixel difference shows exactly what an object drew."""
    frame.blur = None
    frame.world.noise_std = 0.0
    frame.world.shadow = 0.0
    return frame


def _frame_with(rng_seed: int, want: str, size=(320, 240)) -> tuple[Frame, object]:
    for seed in range(rng_seed, rng_seed + 60):
        frame = _quiet(sample_frame(np.random.default_rng(seed), *size))
        rendered = render_frame(frame, np.random.default_rng(0))
        if want in rendered.box_classes:
            return frame, rendered
    raise AssertionError(f"no scene with a {want} in 60 seeds")


def test_ball_box_is_where_the_ball_was_drawn():
    frame, rendered = _frame_with(0, "ball")
    box = rendered.boxes[rendered.box_classes.index("ball")]
    without = render_frame(Frame(frame.world, frame.camera, frame.robots, None), np.random.default_rng(0))
    changed = np.abs(rendered.image.astype(int) - without.image.astype(int)).max(axis=2) > 8
    rows, cols = np.nonzero(changed)
    assert len(rows) >= MIN_VISIBLE_PIXELS
    # Everything the ball changed lies in its box (anti-aliased rim: one pixel of slack) ...
    assert cols.min() >= box[0] - 1 and cols.max() < box[2] + 1 and rows.min() >= box[1] - 1 and rows.max() < box[3] + 1
    # ... and the box holds ball-coloured pixels: bright and grey (white panels) or dark patches.
    x0, y0, x1, y1 = box.astype(int)
    patch = rendered.image[y0:y1, x0:x1].astype(int)
    grey = patch.max(axis=2) - patch.min(axis=2) < 40
    assert (grey & ((patch.mean(axis=2) > 120) | (patch.mean(axis=2) < 70))).mean() > 0.3


def test_line_mask_is_bright_and_on_the_field_lines():
    brighter = []
    for seed in range(8):
        s = render_scene(np.random.default_rng(seed), 320, 240)
        grey = cv2.cvtColor(s.image, cv2.COLOR_BGR2GRAY).astype(float)
        if (s.labels["segmentation"].values == 2).sum() > 200 and (s.labels["segmentation"].values == 1).sum() > 200:
            brighter.append(np.median(grey[s.labels["segmentation"].values == 2]) - np.median(grey[s.labels["segmentation"].values == 1]))
    assert len(brighter) >= 3 and min(brighter) > 25
    # Known geometry: points on the halfway line (x = 0) of an empty field project onto line pixels.
    frame = _quiet(sample_frame(np.random.default_rng(3), 320, 240))
    cam = Camera(320, 240, math.radians(70), (-1.5, 0.3, 0.7), yaw=0.2, pitch=0.35)
    rendered = render_frame(Frame(frame.world, cam, [], None), np.random.default_rng(0))
    pts = np.stack([np.zeros(40), np.linspace(-2.9, 2.9, 40), np.zeros(40)], axis=1)
    uv, z = cam.project(pts)
    inside = np.isfinite(uv).all(axis=1) & (uv[:, 0] >= 0) & (uv[:, 0] < 320) & (uv[:, 1] >= 0) & (uv[:, 1] < 240) & (z < 4)
    assert inside.sum() >= 5
    labels = rendered.seg[uv[inside, 1].astype(int), uv[inside, 0].astype(int)]
    assert (labels == 2).mean() > 0.9
    # A metre beside the halfway line (beyond the centre circle) is grass.
    uv_off, _ = cam.project(pts[inside] + [1.0, 0.0, 0.0])
    ok = (uv_off[:, 0] >= 0) & (uv_off[:, 0] < 320) & (uv_off[:, 1] >= 0) & (uv_off[:, 1] < 240)
    assert ok.sum() >= 3 and (rendered.seg[uv_off[ok, 1].astype(int), uv_off[ok, 0].astype(int)] == 1).all()


def test_keypoints_visible_only_inside_the_frame():
    seen = 0
    for seed in range(10):
        frame = sample_frame(np.random.default_rng(seed), 160, 120)
        rendered = render_frame(frame, np.random.default_rng(0))
        for row, i in enumerate(rendered.robot_index):
            kps = rendered.keypoints[row]
            uv, z = frame.camera.project(humanoid_geometry(frame.robots[i])[3])
            out = ~(np.isfinite(uv).all(axis=1) & (uv[:, 0] >= 0) & (uv[:, 0] < 160) & (uv[:, 1] >= 0) & (uv[:, 1] < 120))
            assert (kps[out, 2] == 0).all()
            labelled = kps[:, 2] > 0
            assert np.allclose(kps[labelled, :2], uv[labelled], atol=1e-3)
            assert (kps[~labelled, :2] == 0).all()
            seen += int(labelled.sum())
    assert seen > 20


def test_robot_truncation_grows_as_the_image_border_cuts_it():
    """A robot in the middle of the view has truncation 0; walked sideways out of the view, the
    share of it beyond the border grows until only a sliver shows."""
    frame = _quiet(sample_frame(np.random.default_rng(1), 320, 240))
    cam = Camera(320, 240, math.radians(70), (0.0, 0.0, 0.6), yaw=0.0, pitch=0.15)
    look = sample_robot_look(np.random.default_rng(0), frame.world.spec)
    frame.world.people, frame.world.clutter = [], []
    truncation, widths = [], []
    for y in (0.0, 1.5, 1.6, 1.75, 1.9):  # the view's edge 2.5 m ahead: about 2.5 tan(35 deg) = 1.75 m aside
        robot = Humanoid(look, sample_pose(np.random.default_rng(0), "standing"), 2.5, y, math.pi)
        rendered = render_frame(Frame(frame.world, cam, [robot], None), np.random.default_rng(0))
        assert rendered.robot_index == [0] and len(rendered.robot_truncation) == 1
        truncation.append(rendered.robot_truncation[0])
        box = rendered.boxes[rendered.box_classes.index("robot")]
        widths.append(float(box[2] - box[0]))
    assert truncation[0] == truncation[1] == 0.0  # at 1.5 m aside the robot still touches no border
    assert 0.0 < truncation[2] < truncation[3] < truncation[4] < 1.0 and 0.3 < truncation[3] < 0.7
    # Cut by the left border only: the visible width is the uncut width (at 1.5 m, wider than in
    # the middle: perspective) less the truncated share.
    for t, w in zip(truncation[2:], widths[2:]):
        assert w == pytest.approx((1 - t) * widths[1], abs=3.0)


def test_keypoints_hidden_by_another_object_are_zero():
    frame = _quiet(sample_frame(np.random.default_rng(1), 320, 240))
    spec = frame.world.spec
    cam = Camera(320, 240, math.radians(70), (0.0, 0.0, 0.6), yaw=0.0, pitch=0.15)
    look = sample_robot_look(np.random.default_rng(0), spec)
    robot = Humanoid(look, sample_pose(np.random.default_rng(0), "standing"), 2.5, 0.0, math.pi)
    # A low crate between camera and robot hides the feet but not the head.
    crate = box_solids(np.array([[1.2, 0.0, 0.18]]), np.eye(3)[None], np.array([[0.1, 0.4, 0.18]]), np.array([[90.0, 60.0, 40.0]]), [1])
    frame.world.people, frame.world.clutter = [], crate
    rendered = render_frame(Frame(frame.world, cam, [robot], None), np.random.default_rng(0))
    assert rendered.box_classes.count("robot") == 1 and rendered.robot_index == [0]
    v = rendered.keypoints[0, :, 2]
    names = list(KEYPOINT_NAMES)
    assert v[names.index("head")] == 2 and v[names.index("trunk")] == 2
    assert v[names.index("right_foot")] == 0 and v[names.index("left_foot")] == 0
    frame.world.clutter = []
    clear = render_frame(Frame(frame.world, cam, [robot], None), np.random.default_rng(0))
    assert (clear.keypoints[0, [names.index("right_foot"), names.index("left_foot")], 2] > 0).all()
    robot_box = rendered.boxes[rendered.box_classes.index("robot")]
    clear_box = clear.boxes[clear.box_classes.index("robot")]
    assert clear_box[3] > robot_box[3]  # with the crate, the visible box ends above it


def test_boxes_lie_in_the_image_for_both_leagues():
    for league in ("kid", "adult"):
        for seed in range(3):
            s = render_scene(np.random.default_rng(seed), 200, 150, league=league)
            assert s.labels["boxes"].xyxy.shape == (len(s.labels["boxes"].classes), 4)
            if len(s.labels["boxes"].xyxy):
                assert (s.labels["boxes"].xyxy[:, 0] >= 0).all() and (s.labels["boxes"].xyxy[:, 2] <= 200).all() and (s.labels["boxes"].xyxy[:, 3] <= 150).all()
                assert (s.labels["boxes"].xyxy[:, 2] > s.labels["boxes"].xyxy[:, 0]).all() and (s.labels["boxes"].xyxy[:, 3] > s.labels["boxes"].xyxy[:, 1]).all()
            assert s.labels["keypoints"].xyv.shape[0] == s.labels["boxes"].classes.count("robot")
    with pytest.raises(SynthError, match="unknown league 'mini'"):
        render_scene(np.random.default_rng(0), league="mini")


def test_ground_pass_writes_every_pixel(monkeypatch):
    # The ground pass leaves its image uninitialised (np.empty) and relies on the floor rows
    # and the wall rows covering every pixel between them; poisoned memory shows any gap.
    real_empty = np.empty

    def nan_empty(shape, dtype=float, *args, **kwargs):
        out = real_empty(shape, dtype, *args, **kwargs)
        if np.dtype(dtype).kind == "f":
            out.fill(np.nan)
        return out

    monkeypatch.setattr(np, "empty", nan_empty)
    for i, (w, h) in enumerate([(64, 48), (161, 121), (33, 17)] * 8):
        frame = sample_frame(np.random.default_rng([5, i]), w, h, league=("kid", "adult")[i % 2])
        image, seg = ground_and_walls(frame.world, frame.camera)
        assert image.shape == (h, w, 3) and np.isfinite(image).all()
        assert set(np.unique(seg)) <= {0, 1, 2}


def test_coco_folder_round_trip(tmp_path):
    from pycocotools.coco import COCO

    ann_path = write_dataset(tmp_path / "ds", 5, seed=4, width=160, height=120, progress=False)
    data = json.loads(ann_path.read_text())
    assert [c["name"] for c in data["categories"]] == ["ball", "goalpost", "robot"]
    robot_cat = data["categories"][2]
    assert robot_cat["keypoints"] == list(KEYPOINT_NAMES) and robot_cat["skeleton"] == [[2, 1], [2, 3], [2, 4], [2, 5], [2, 6]]
    coco = COCO(str(ann_path))
    assert len(coco.getImgIds()) == 5
    robots = [a for a in data["annotations"] if a["category_id"] == 3]
    assert robots and all(len(a["keypoints"]) == 18 and a["num_keypoints"] == sum(v > 0 for v in a["keypoints"][2::3]) for a in robots)

    loaded = load_synthetic(SourceConfig(kind="synthetic", path=str(tmp_path / "ds")))
    fresh = SyntheticSource(5, seed=4, width=160, height=120)
    assert len(loaded) == 5
    for a, b in zip(loaded, fresh):
        assert a.labels["boxes"].classes == b.labels["boxes"].classes and a.group == b.group
        assert np.allclose(a.labels["boxes"].xyxy, b.labels["boxes"].xyxy, atol=1e-3) and np.allclose(a.labels["keypoints"].xyv, b.labels["keypoints"].xyv, atol=1e-3)
        assert np.array_equal(a.labels["segmentation"].values, b.labels["segmentation"].values)
        assert np.abs(a.image.astype(int) - b.image.astype(int)).mean() < 8  # JPEG
    for image_id in range(1, 6):  # bbox is [x, y, w, h] of the sample's xyxy box, in order
        bboxes = [a["bbox"] for a in data["annotations"] if a["image_id"] == image_id]
        xyxy = fresh[image_id - 1].labels["boxes"].xyxy
        assert np.allclose(np.asarray(bboxes).reshape(-1, 4), np.concatenate([xyxy[:, :2], xyxy[:, 2:] - xyxy[:, :2]], axis=1), atol=1e-3)
    with pytest.raises(OutputError, match="already exists"):
        write_dataset(tmp_path / "ds", 1, seed=0, width=64, height=48, progress=False)


def test_load_synthetic_bad_input_names_the_file(tmp_path):
    with pytest.raises(SynthError, match="no_such"):
        load_synthetic(SourceConfig(kind="synthetic", path=str(tmp_path / "no_such")))
    with pytest.raises(SynthError, match="annotations.json: not found"):
        load_synthetic(SourceConfig(kind="synthetic", path=str(tmp_path)))
    write_dataset(tmp_path / "ds", 2, seed=0, width=64, height=48, progress=False)
    (tmp_path / "ds" / "images" / "000001.jpg").unlink()
    with pytest.raises(SynthError, match="000001.jpg: missing"):
        load_synthetic(SourceConfig(kind="synthetic", path=str(tmp_path / "ds")))
    (tmp_path / "ds" / "annotations.json").write_text("{not json")
    with pytest.raises(SynthError, match="not valid JSON"):
        load_synthetic(SourceConfig(kind="synthetic", path=str(tmp_path / "ds")))


def test_generate_source_is_lazy_and_reproducible():
    cfg = SourceConfig(kind="synthetic", path="generate", options={"count": 1000000, "seed": 2, "width": 64, "height": 48})
    source = load_synthetic(cfg)
    assert len(source) == 1000000
    assert _same(source[123456], SyntheticSource(1000000, 2, 64, 48)[123456])
    part = source[10:13]
    assert isinstance(part, SyntheticSource) and len(part) == 3 and _same(part[0], source[10])
    assert source[-1].image_id == "999999"
    with pytest.raises(SynthError, match="unknown option"):
        load_synthetic(SourceConfig(kind="synthetic", path="generate", options={"count": 2, "colour": "red"}))
    with pytest.raises(SynthError, match="count"):
        load_synthetic(SourceConfig(kind="synthetic", path="generate", options={"count": "many"}))
    # Without a count (`eval --data synthetic:generate`): the limit, else DEFAULT_SCENES.
    assert len(load_synthetic(SourceConfig(kind="synthetic", path="generate", limit=7))) == 7
    assert len(load_synthetic(SourceConfig(kind="synthetic", path="generate"))) == DEFAULT_SCENES


def _read_match(path):
    stamps, images, truths, log_times = [], [], [], []
    with open(path, "rb") as f:
        reader = make_reader(f, decoder_factories=[DecoderFactory()])
        summary = reader.get_summary()
        topics = {ch.topic: summary.schemas[ch.schema_id].name for ch in summary.channels.values()}
        for _, _channel, message, decoded in reader.iter_decoded_messages(topics=[IMAGE_TOPIC], log_time_order=True):
            stamps.append(decoded.header.stamp.sec * 10**9 + decoded.header.stamp.nanosec)
            assert decoded.format == "jpeg" and decoded.header.frame_id == "camera_optical_frame"
            images.append(cv2.imdecode(np.frombuffer(bytes(decoded.data), np.uint8), cv2.IMREAD_COLOR))
            log_times.append(message.log_time)
        f.seek(0)
        for _, channel, message in make_reader(f).iter_messages(topics=[GROUND_TRUTH_TOPIC], log_time_order=True):
            assert channel.message_encoding == "json"
            truths.append(json.loads(message.data))
    return topics, stamps, images, truths, log_times


def test_match_recording_reads_back(tmp_path):
    summary = render_match(tmp_path / "m.mcap", seconds=1.0, fps=4, seed=3, width=160, height=120, progress=False)
    assert summary["frames"] == 4
    topics, stamps, images, truths, log_times = _read_match(tmp_path / "m.mcap")
    assert topics == {IMAGE_TOPIC: "sensor_msgs/msg/CompressedImage", GROUND_TRUTH_TOPIC: "unified_net.SyntheticGroundTruth", "/camera/camera_info": "sensor_msgs/msg/CameraInfo",
                      "/tf": "tf2_msgs/msg/TFMessage", "/tf_static": "tf2_msgs/msg/TFMessage"}
    assert len(images) == len(truths) == 4
    assert np.allclose(np.diff(stamps), 0.25e9) and all(lt > st for lt, st in zip(log_times, stamps))
    assert all(im is not None and im.shape == (120, 160, 3) for im in images)
    assert [t["stamp"]["sec"] * 10**9 + t["stamp"]["nanosec"] for t in truths] == stamps
    seg = cv2.imdecode(np.frombuffer(base64.b64decode(truths[0]["segmentation_png"]), np.uint8), cv2.IMREAD_UNCHANGED)
    assert seg.shape == (120, 160) and seg.max() <= 2
    # Same seed, same recording.
    render_match(tmp_path / "again.mcap", seconds=1.0, fps=4, seed=3, width=160, height=120, progress=False)
    assert (tmp_path / "again.mcap").read_bytes() == (tmp_path / "m.mcap").read_bytes()
    with pytest.raises(SynthError, match="fps"):
        render_match(tmp_path / "x.mcap", seconds=1.0, fps=0, seed=0)


def test_match_is_temporally_coherent(tmp_path):
    render_match(tmp_path / "m.mcap", seconds=2.0, fps=5, seed=5, width=160, height=120, progress=False)
    _, _, images, truths, _ = _read_match(tmp_path / "m.mcap")
    cams = [t["camera"] for t in truths]
    steps = [math.dist(a["position"], b["position"]) for a, b in zip(cams, cams[1:])]
    assert max(steps) < 0.2  # the observer walks, it does not jump
    pans = [abs((b["yaw"] - a["yaw"] + math.pi) % (2 * math.pi) - math.pi) for a, b in zip(cams, cams[1:])]
    assert max(pans) < 0.5
    balls = [t["ball_world"] for t in truths]
    assert max(math.dist(a, b) for a, b in zip(balls, balls[1:])) < 3.0 / 5 + 1e-6


def test_committed_sample_log_reads_back(repo_root):
    path = repo_root / "logs" / "sample_match.mcap"
    assert path.is_file() and path.stat().st_size < 4_000_000
    topics, stamps, images, truths, _ = _read_match(path)
    assert set(topics) == {IMAGE_TOPIC, GROUND_TRUTH_TOPIC, "/camera/camera_info", "/tf", "/tf_static"}
    assert len(images) == len(truths) >= 50
    assert all(b > a for a, b in zip(stamps, stamps[1:]))
    assert all(im is not None and im.shape == (480, 640, 3) for im in images[:: max(1, len(images) // 10)])
    assert sum(len(t["robots"]) for t in truths) > 0 and sum(any(d["class"] == "ball" for d in t["detections"]) for t in truths) > 0


def test_cli_writes_a_folder_and_reports_bad_arguments(tmp_path, capsys):
    assert cli_main(["synth", "--out", str(tmp_path / "cli"), "--count", "2", "--width", "64", "--height", "48", "--no-progress"]) == 0
    assert (tmp_path / "cli" / "annotations.json").is_file() and len(list((tmp_path / "cli" / "masks").glob("*.png"))) == 2
    assert cli_main(["synth", "--out", str(tmp_path / "cli2"), "--no-progress"]) == 2
    assert "--count" in capsys.readouterr().err
    (tmp_path / "a_file").write_text("not a folder")
    assert cli_main(["synth", "--match", str(tmp_path / "a_file" / "m.mcap"), "--seconds", "1", "--no-progress"]) == 2  # its folder cannot be made
    err = capsys.readouterr().err
    assert "a_file" in err and "Traceback" not in err


def test_bench_synth_reports_a_rate():
    assert bench_synth(2, 64, 48) > 0


def test_field_marks_lie_where_the_lines_meet():
    """L: the end of exactly two segments at a right angle; T: the end of one segment on the
    inside of another; X: on the halfway line or the penalty/centre marks' crosses."""
    from unified_net.core.field import LEAGUES, field_lines, field_marks

    for spec in LEAGUES.values():
        segs = [(np.array(a), np.array(b)) for a, b in field_lines(spec)]

        def ends_at(p, segs=segs):
            return [s for s in segs if np.allclose(s[0], p) or np.allclose(s[1], p)]

        def inside(p, segs=segs):  # segments that p lies on, strictly between their ends
            found = []
            for a, b in segs:
                d, q = b - a, p - a
                if abs(d[0] * q[1] - d[1] * q[0]) < 1e-9 and 1e-9 < np.dot(q, d) < np.dot(d, d) - 1e-9:
                    found.append((a, b))
            return found

        marks = field_marks(spec)
        assert [k for k, _ in marks].count("L") == 12 and [k for k, _ in marks].count("T") == 10 and [k for k, _ in marks].count("X") == 5
        for kind, p in marks:
            p = np.array(p)
            if kind == "L":
                (a, b) = ends_at(p)
                da, db = a[1] - a[0], b[1] - b[0]
                assert abs(np.dot(da, db)) < 1e-9, (spec.name, p)
            elif kind == "T":
                assert ends_at(p) and inside(p), (spec.name, p)
            else:
                assert inside(p) or abs(p[0]) == 0.0, (spec.name, p)


def test_synthetic_scenes_label_the_visible_marks_on_request():
    from unified_net.synth.dataset import SyntheticSource

    plain, marked = SyntheticSource(6, seed=3, width=320, height=240), SyntheticSource(6, seed=3, width=320, height=240, marks=True)
    seen = 0
    for a, b in zip(plain, marked):
        assert np.array_equal(a.image, b.image)
        assert "marks" not in a.labels and b.labels["boxes"].classes == a.labels["boxes"].classes
        marks = b.labels["marks"]
        assert set(marks.classes) <= {"L", "T", "X"} and marks.labelled == {"L", "T", "X"}
        for u, v in marks.xy.astype(int):
            assert (b.labels["segmentation"].values[v - 1 : v + 2, u - 1 : u + 2] == 2).any()  # on a visible line pixel
        seen += len(marks.classes)
    assert seen >= 10


def test_synth_match_makes_its_output_folder_as_every_output_does(tmp_path):
    from unified_net.cli.main import main

    out = tmp_path / "new" / "folder" / "m.mcap"
    assert main(["synth", "--match", str(out), "--seconds", "0.5", "--fps", "2", "--width", "160", "--height", "120", "--no-progress"]) == 0
    assert out.is_file() and out.stat().st_size > 0
