"""`unified-net info` on real files: the four real rosbag2 recordings and a sqlite3 bag written
by rosbags with a camera, its CameraInfo and TF; the no-image error of `infer` lists the same."""

from __future__ import annotations

import json

import numpy as np
from rosbags.rosbag2 import StoragePlugin, Writer
from rosbags.typesys import Stores, get_typestore

from unified_net.cli import main as cli

T0 = 1_700_000_000_000_000_000
MS = 1_000_000
STORE = get_typestore(Stores.ROS2_HUMBLE)


def _stamp(t):
    return STORE.types["builtin_interfaces/msg/Time"](sec=t // 10**9, nanosec=t % 10**9)


def _header(t, frame):
    return STORE.types["std_msgs/msg/Header"](stamp=_stamp(t), frame_id=frame)


def _tf(t, parent, child):
    g = STORE.types
    tr = g["geometry_msgs/msg/Transform"](translation=g["geometry_msgs/msg/Vector3"](x=1.0, y=0.0, z=0.5), rotation=g["geometry_msgs/msg/Quaternion"](x=0.0, y=0.0, z=0.0, w=1.0))
    return g["tf2_msgs/msg/TFMessage"](transforms=[g["geometry_msgs/msg/TransformStamped"](header=_header(t, parent), child_frame_id=child, transform=tr)])


def test_info_marks_images_with_their_camera_info_and_tf(tmp_path, capsys, shared_data):
    g = STORE.types
    bag = tmp_path / "bag"
    jpeg = (shared_data / "frames" / "frame0256.jpg").read_bytes()
    with Writer(bag, version=8, storage_plugin=StoragePlugin.SQLITE3) as w:
        img = w.add_connection("/head/image_raw/compressed", "sensor_msgs/msg/CompressedImage", typestore=STORE)
        info = w.add_connection("/head/camera_info", "sensor_msgs/msg/CameraInfo", typestore=STORE)
        tf = w.add_connection("/tf", "tf2_msgs/msg/TFMessage", typestore=STORE)
        static = w.add_connection("/tf_static", "tf2_msgs/msg/TFMessage", typestore=STORE)
        w.write(static, T0, STORE.serialize_cdr(_tf(T0, "base_footprint", "head"), "tf2_msgs/msg/TFMessage"))
        roi = g["sensor_msgs/msg/RegionOfInterest"](x_offset=0, y_offset=0, height=0, width=0, do_rectify=False)
        for i in range(11):  # 20 Hz camera, 10 Hz camera info, 40 Hz TF
            t = T0 + i * 50 * MS
            msg = g["sensor_msgs/msg/CompressedImage"](header=_header(t, "head"), format="jpeg", data=np.frombuffer(jpeg, np.uint8))
            w.write(img, t, STORE.serialize_cdr(msg, msg.__msgtype__))
            if i % 2 == 0:
                ci = g["sensor_msgs/msg/CameraInfo"](header=_header(t, "head"), height=480, width=640, distortion_model="plumb_bob", d=np.zeros(5), k=np.eye(3).ravel(),
                                                     r=np.eye(3).ravel(), p=np.zeros(12), binning_x=0, binning_y=0, roi=roi)
                w.write(info, t, STORE.serialize_cdr(ci, ci.__msgtype__))
            if i < 10:
                for k in range(2):
                    w.write(tf, t + k * 25 * MS, STORE.serialize_cdr(_tf(t + k * 25 * MS, "map", "base_footprint"), "tf2_msgs/msg/TFMessage"))
    assert cli.main(["info", str(bag)]) == 0
    out = capsys.readouterr().out.splitlines()
    assert out[0] == f"{bag}: rosbag2 folder (sqlite3 storage, 1 file)"
    assert out[1].startswith("duration 0.50 s (2023-11-14T22:13:20.000Z .. 2023-11-14T22:13:20.500Z), 38 messages, 4 topics")
    rows = {line.split()[0]: line.split() for line in out[3:]}
    assert rows["/head/image_raw/compressed"][1:5] == ["sensor_msgs/msg/CompressedImage", "11", "20.0", "Hz"]
    assert "IMAGE (camera info: /head/camera_info; tf: /tf, /tf_static)" in " ".join(rows["/head/image_raw/compressed"])
    assert rows["/head/camera_info"][2:4] == ["6", "10.0"] and "CAMERA INFO of /head/image_raw/compressed" in " ".join(rows["/head/camera_info"])
    assert rows["/tf"][2:4] == ["20", "40.0"] and rows["/tf"][-1] == "TF"
    assert rows["/tf_static"][2:4] == ["1", "-"]
    assert cli.main(["info", str(bag), "--json"]) == 0
    d = json.loads(capsys.readouterr().out)
    assert d["messages"] == 38 and d["duration_s"] == 0.5 and d["kind"] == "rosbag2 folder (sqlite3 storage, 1 file)"
    assert d["topics"]["/head/image_raw/compressed"] == {"type": "sensor_msgs/msg/CompressedImage", "count": 11, "rate_hz": 20.0, "role": "image",
                                                          "camera_info": "/head/camera_info", "tf": ["/tf", "/tf_static"]}


def test_info_on_the_real_rosbag2_files(shared_data, capsys):
    for path in sorted((shared_data / "mcap").glob("*.mcap")):
        assert cli.main(["info", str(path)]) == 0
        out = capsys.readouterr().out
        assert out.startswith(f"{path}: MCAP file\n") and "no image topic" in out
    cli.main(["info", str(shared_data / "mcap" / "rosbag2__talker.mcap")])
    rows = {line.split()[0]: line.split() for line in capsys.readouterr().out.splitlines()[3:]}
    assert rows["/rosout"][1:5] == ["rcl_interfaces/msg/Log", "10", "2.0", "Hz"]


def test_info_and_infer_errors_are_one_line(tmp_path, capsys, shared_data, tiny_ckpt):
    (tmp_path / "five.mcap").write_bytes(b"\x89MCAP")
    assert cli.main(["info", str(tmp_path / "five.mcap")]) == 2
    err = capsys.readouterr().err.strip()
    assert err.startswith(f"error: {tmp_path / 'five.mcap'}: only 5 bytes") and "\n" not in err
    # No image topic: the error line, then the listing of what the log holds.
    talker = shared_data / "mcap" / "rosbag2__talker.mcap"
    assert cli.main(["infer", str(talker), "--model", str(tiny_ckpt)]) == 2
    err = capsys.readouterr().err.splitlines()
    assert err[0].startswith(f"error: {talker}: no image topic") and err[1] == f"{talker}: MCAP file"
    assert any(line.split()[:3] == ["/topic", "std_msgs/msg/String", "10"] for line in err)


def test_counts_are_singular_for_one():
    from unified_net.cli.info import _count

    assert (_count(1, "topic"), _count(4, "topic"), _count(0, "message")) == ("1 topic", "4 topics", "0 messages")


def test_infer_help_names_every_input_and_model_kind():
    import subprocess
    import sys

    out = subprocess.run([sys.executable, "-m", "unified_net", "infer", "--help"], capture_output=True, text=True, check=True).stdout
    flat = " ".join(out.split())
    assert "rosbag2 folder" in flat and ".db3" in flat and ".safetensors" in flat and ".onnx" in flat


def test_a_topic_whose_log_times_are_not_times_has_no_rate():
    from unified_net.io.log_reader import TopicStats

    assert abs(TopicStats("x", count=31, first_ns=0, last_ns=1_000_000_000).rate_hz - 30.0) < 1e-9
    assert TopicStats("x", count=90, first_ns=0, last_ns=209).rate_hz is None  # 90 messages in 209 ns: sequence numbers
    assert TopicStats("x", count=1, first_ns=5, last_ns=5).rate_hz is None
