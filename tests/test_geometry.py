"""Camera geometry: distortion models against OpenCV's own projection, the TF chain against
hand-computed transforms and against the renderer's cameras, and ground positions of synthetic
frames (recorded with CameraInfo and TF) against their ground truth; then `infer` end to end."""

from __future__ import annotations

import json
import math

import cv2
import numpy as np
import pytest
import rerun.chunk as rrc

from unified_net.cli import main as cli
from unified_net.io.geometry import CameraModel, GroundProjector, TfBuffer, matrix_quaternion, quaternion_matrix
from unified_net.io.log_files import open_log
from unified_net.io.mcap_io import Ros2ImageWriter
from unified_net.io.rerun_log import topic_root
from unified_net.synth.camera import Camera
from unified_net.synth.match import CAMERA_FRAME, GROUND_TRUTH_TOPIC, IMAGE_TOPIC, render_match

T0 = 1_700_000_000_000_000_000


def _rz(a):
    c, s = math.cos(a), math.sin(a)
    return np.array([[c, -s, 0], [s, c, 0], [0, 0, 1.0]])


def _ry(a):
    c, s = math.cos(a), math.sin(a)
    return np.array([[c, 0, s], [0, 1.0, 0], [-s, 0, c]])


@pytest.mark.parametrize("model, D", [("plumb_bob", [-0.2, 0.05, 0.001, -0.002, 0.01]),
                                      ("rational_polynomial", [-0.1, 0.02, 0.0, 0.0, 0.0, 0.05, 0.01, 0.0]),
                                      ("equidistant", [0.05, -0.01, 0.002, 0.0])])
def test_rays_invert_opencv_projection(model, D):
    K = np.array([[400.0, 0, 319.5], [0, 410.0, 239.5], [0, 0, 1]])
    rng = np.random.default_rng(0)
    xy = rng.uniform(-0.6, 0.6, (50, 2))
    pts = np.column_stack([xy, np.ones(50)])
    if model == "equidistant":
        uv = cv2.fisheye.projectPoints(pts[None], np.zeros(3), np.zeros(3), K, np.array(D))[0][0]
    else:
        uv = cv2.projectPoints(pts, np.zeros(3), np.zeros(3), K, np.array(D))[0][:, 0]
    cam = CameraModel(640, 480, K, np.array(D), model)
    rays = cam.rays(uv + 0.5)  # result pixels have their edges at integers
    assert np.abs(rays[:, :2] - xy).max() < 1e-6 and np.all(rays[:, 2] == 1)


def _tf_msg(stamp, parent, child, t, R):
    q = matrix_quaternion(R)
    return {"transforms": [{"header": {"stamp": {"sec": stamp // 10**9, "nanosec": stamp % 10**9}, "frame_id": parent}, "child_frame_id": child,
                            "transform": {"translation": dict(zip("xyz", t)), "rotation": dict(zip("xyzw", q))}}]}


def test_tf_chain_interpolates_and_composes_over_three_edges():
    tf = TfBuffer()
    tf.add(_tf_msg(T0, "map", "base", (1.0, 2.0, 0.0), _rz(0.0)))
    tf.add(_tf_msg(T0 + 10**9, "map", "base", (3.0, 2.0, 0.0), _rz(math.pi / 2)))
    tf.add(_tf_msg(T0, "base", "head", (0.0, 0.0, 0.5), _ry(0.3)))
    tf.add(_tf_msg(T0 + 10**9, "base", "head", (0.0, 0.0, 0.5), _ry(0.3)))
    tf.add(_tf_msg(0, "head", "optical", (0.1, 0.0, 0.0), np.array([[0, 0, 1], [-1, 0, 0], [0, -1, 0.0]])), static=True)
    m = tf.lookup("map", "optical", T0 + 5 * 10**8)
    # By hand: half way, base at (2, 2, 0) turned 45 degrees; the head 0.5 m up, tilted 0.3 rad.
    base = np.eye(4)
    base[:3, :3], base[:3, 3] = _rz(math.pi / 4), (2.0, 2.0, 0.0)
    head = np.eye(4)
    head[:3, :3], head[:3, 3] = _ry(0.3), (0.0, 0.0, 0.5)
    optical = np.eye(4)
    optical[:3, :3], optical[:3, 3] = [[0, 0, 1], [-1, 0, 0], [0, -1, 0]], (0.1, 0.0, 0.0)
    assert np.allclose(m, base @ head @ optical, atol=1e-9)
    assert np.allclose(tf.lookup("optical", "map", T0 + 5 * 10**8), np.linalg.inv(base @ head @ optical), atol=1e-9)
    assert np.allclose(tf.lookup("base", "head", T0 + 3 * 10**9 // 10), head)
    assert tf.lookup("map", "optical", T0 + 2 * 10**9) is None  # far beyond the last transform
    assert tf.lookup("map", "elsewhere", T0) is None
    assert np.allclose(quaternion_matrix(matrix_quaternion(_rz(2.5) @ _ry(-0.7))), _rz(2.5) @ _ry(-0.7))


@pytest.fixture(scope="module")
def match(tmp_path_factory):
    path = tmp_path_factory.mktemp("match") / "m.mcap"
    render_match(path, seconds=6.0, fps=4, seed=7, width=320, height=240, include_masks=False, progress=False)
    reader = open_log(path)
    truths = [json.loads(rec.raw[2].data) for rec in reader._records([GROUND_TRUTH_TOPIC])]
    return path, GroundProjector.from_log(reader, [IMAGE_TOPIC]), truths


def test_tf_of_a_synthetic_match_is_the_rendered_camera(match):
    _, projector, truths = match
    for t in truths:
        stamp = t["stamp"]["sec"] * 10**9 + t["stamp"]["nanosec"]
        c = t["camera"]
        cam = Camera(c["width"], c["height"], math.radians(c["hfov_deg"]), c["position"], c["yaw"], c["pitch"], c["roll"])
        m = projector.tf.lookup("map", CAMERA_FRAME, stamp)
        assert np.allclose(m[:3, 3], c["position"], atol=1e-3)
        assert np.allclose(m[:3, :3], cam.rotation.T, atol=1e-3)
        info = projector.camera(IMAGE_TOPIC, stamp)
        assert info.K[0, 0] == pytest.approx(c["fx"], abs=1e-3) and info.K[0, 2] == c["cx"] - 0.5
        assert list(info.D[:2]) == pytest.approx([c["k1"], c["k2"]], abs=1e-6)


def test_ball_ground_positions_match_the_ground_truth(match):
    _, projector, truths = match
    errors = []
    for t in truths:
        stamp = t["stamp"]["sec"] * 10**9 + t["stamp"]["nanosec"]
        for d in t["detections"]:
            x1, y1, x2, y2 = d["box"]
            if d["class"] != "ball" or x1 <= 0 or y1 <= 0 or x2 >= t["width"] or y2 >= t["height"]:
                continue  # a box cut by the image border has no centre on the ball
            xy, ok, view = projector.ground_points(IMAGE_TOPIC, CAMERA_FRAME, stamp, np.array([[(x1 + x2) / 2, (y1 + y2) / 2]]), np.array([0.075]))
            assert ok[0] and view.ground_frame == "map"
            errors.append(math.dist(xy[0], t["ball_world"][:2]))
    assert len(errors) >= 5
    assert np.median(errors) < 0.05, errors


def test_rays_that_miss_the_ground_get_no_position():
    # A camera 1 m up looking along map x (optical z = x, optical x = -y, optical y = -z).
    tf = TfBuffer()
    tf.add(_tf_msg(0, "map", "cam", (0.0, 0.0, 1.0), np.array([[0, 0, 1], [-1, 0, 0], [0, -1, 0.0]])), static=True)
    cam = CameraModel(640, 480, np.array([[500.0, 0, 319.5], [0, 500.0, 239.5], [0, 0, 1]]), np.zeros(5), "plumb_bob", "cam")
    projector = GroundProjector({"/c": [(0, cam)]}, tf, max_distance=10.0)
    # Above the horizon, on it, 1 m below the optical axis at 2 m (-> x = 2), and 0.05 rad down (-> x = 20 m, too far).
    uv = np.array([[320.0, 100.0], [320.0, 240.0], [320.0, 240.0 + 250.0 * 1], [320.0, 240.0 + 25.0]])
    xy, ok, view = projector.ground_points("/c", "cam", T0, uv, np.zeros(4))
    assert ok.tolist() == [False, False, True, False] and view.ground_frame == "map"
    assert np.allclose(xy[2], (2.0, 0.0))
    assert GroundProjector({"/c": [(0, cam)]}, tf, ground_frames=("odom",)).view("/c", "cam", T0) is None


def test_infer_writes_ground_positions_and_the_3d_view(match, tiny_ckpt, tmp_path, capsys):
    path, _, truths = match
    out = tmp_path / "out"
    assert cli.main(["infer", str(path), "--model", str(tiny_ckpt), "--jsonl", str(out / "r.jsonl"), "--rrd", str(out / "r.rrd"), "--every", "4", "--no-progress"]) == 0
    lines = [json.loads(line) for line in (out / "r.jsonl").read_text().splitlines()]
    assert len(lines) == 6 and all(d["ground_frame"] == "map" for d in lines)
    located = [det for d in lines for det in d["detections"] if "ground" in det]
    assert located and all(len(det["ground"]) == 2 for det in located)
    entities = {}
    for chunk in rrc.RrdReader(out / "r.rrd").stream():
        entities.setdefault(chunk.entity_path, set()).update(chunk.to_record_batch().schema.names)
    root = topic_root(IMAGE_TOPIC)
    assert any("Pinhole:image_from_camera" in n for n in entities[root]) and any("Transform3D:translation" in n for n in entities[root])
    assert any("Points3D:positions" in n for n in entities[f"/field{root}/ball_goal"])
    assert any("LineStrips3D:strips" in n for n in entities["/field/lines"])


def test_without_camera_info_pixels_only_and_the_summary_says_so(tmp_path, tiny_ckpt, shared_data, capsys):
    path = tmp_path / "plain.mcap"
    with Ros2ImageWriter(path) as w:
        w.write_compressed("/cam/image_raw/compressed", T0, (shared_data / "frames" / "frame0256.jpg").read_bytes())
    assert cli.main(["infer", str(path), "--model", str(tiny_ckpt), "--jsonl", str(tmp_path / "r.jsonl"), "--no-progress"]) == 0
    assert "/cam/image_raw/compressed: pixels only: no CameraInfo for this camera" in capsys.readouterr().err
    (line,) = [json.loads(x) for x in (tmp_path / "r.jsonl").read_text().splitlines()]
    assert "ground_frame" not in line and all("ground" not in d for d in line["detections"])


def test_slerp_takes_the_shorter_way_and_halves_the_angle():
    from unified_net.io.geometry import _slerp

    q0 = matrix_quaternion(np.eye(3))
    q1 = matrix_quaternion(_rz(2.0))
    half = _slerp(q0, -q1, 0.5)  # the same rotation as q1, given the other way round
    assert np.allclose(quaternion_matrix(half), _rz(1.0))
    assert np.allclose(quaternion_matrix(_slerp(q0, q1, 0.0)), np.eye(3)) and np.allclose(quaternion_matrix(_slerp(q0, q1, 1.0)), _rz(2.0))
