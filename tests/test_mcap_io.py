"""MCAP reading and writing on real files: recordings written here with the mcap library
(real JPEG/PNG frames from ../shared/data/frames), the four real rosbag2 recordings, and
a written file cut off mid-write."""

from __future__ import annotations

import logging

import cv2
import numpy as np
import pytest
from mcap.records import Channel, Message, Schema

from unified_net.io.image_sources import decode_message, raw_to_bgr
from unified_net.io.mcap_io import McapImageReader, McapReadError, NoImageTopicError, Ros2ImageWriter

T0 = 1_700_000_000_000_000_000
MS = 1_000_000


@pytest.fixture(scope="module")
def jpegs(shared_data):
    return [p.read_bytes() for p in sorted((shared_data / "frames").glob("*.jpg"))]


@pytest.fixture(scope="module")
def small_bgr(shared_data):
    image = cv2.imread(str(shared_data / "frames" / "frame0256.jpg"))
    return np.ascontiguousarray(cv2.resize(image, (64, 48), interpolation=cv2.INTER_AREA))


def test_ros2_compressed_round_trip_in_log_time_order(tmp_path, jpegs, shared_data):
    png = (shared_data / "frames" / "montreal-game02_aa_000001.png").read_bytes()
    path = tmp_path / "cam.mcap"
    # Written out of log-time order: the reader must sort by log time, and report the
    # header stamp (capture time), not the log time.
    log_times = [T0 + 30 * MS, T0 + 10 * MS, T0 + 20 * MS]
    with Ros2ImageWriter(path) as w:
        w.write_compressed("/cam", T0 + 1, jpegs[0], log_time_ns=log_times[0])
        w.write_compressed("/cam", T0 + 2, png, format="png", log_time_ns=log_times[1])
        w.write_compressed("/cam", T0 + 3, jpegs[1], format="bgr8; jpeg compressed bgr8", log_time_ns=log_times[2])
    msgs = list(McapImageReader(path))
    assert [m.log_time_ns for m in msgs] == sorted(log_times)
    assert [m.stamp_ns for m in msgs] == [T0 + 2, T0 + 3, T0 + 1]
    assert [m.data for m in msgs] == [png, jpegs[1], jpegs[0]]
    frames = [decode_message(m, i) for i, m in enumerate(msgs)]
    assert [f.media_type for f in frames] == ["image/png", "image/jpeg", "image/jpeg"]
    expected = cv2.imdecode(np.frombuffer(png, np.uint8), cv2.IMREAD_COLOR)
    assert np.array_equal(frames[0].image, expected)


def _bayer(bgr: np.ndarray, pattern: str) -> np.ndarray:
    """Mosaic a BGR image: pattern names the colours of the 2x2 cell in reading order."""
    channel = {"r": 2, "g": 1, "b": 0}
    out = np.empty(bgr.shape[:2], np.uint8)
    for k, c in enumerate(pattern):
        dy, dx = divmod(k, 2)
        out[dy::2, dx::2] = bgr[dy::2, dx::2, channel[c]]
    return out


def _raw_layout(bgr: np.ndarray, encoding: str) -> np.ndarray:
    if encoding == "bgr8":
        return bgr
    if encoding == "rgb8":
        return bgr[..., ::-1]
    if encoding == "mono8":
        return cv2.cvtColor(bgr, cv2.COLOR_BGR2GRAY)
    if encoding.startswith("bayer_"):
        return _bayer(bgr, encoding[6:10])
    if encoding in ("yuv422", "uyvy"):
        return cv2.cvtColor(bgr, cv2.COLOR_BGR2YUV_UYVY)
    return cv2.cvtColor(bgr, cv2.COLOR_BGR2YUV_YUYV)


RAW_ENCODINGS = ["rgb8", "bgr8", "mono8", "bayer_rggb8", "bayer_bggr8", "bayer_gbrg8", "bayer_grbg8", "yuv422", "yuyv", "uyvy"]


@pytest.mark.parametrize("encoding", RAW_ENCODINGS)
def test_ros2_raw_image_encodings_with_padded_rows(tmp_path, small_bgr, encoding):
    layout = np.ascontiguousarray(_raw_layout(small_bgr, encoding))
    row = layout.shape[1] * (layout.shape[2] if layout.ndim == 3 else 1)
    path = tmp_path / "raw.mcap"
    with Ros2ImageWriter(path) as w:
        w.write_raw("/raw", T0, layout, encoding, step=row + 13)
    (msg,) = list(McapImageReader(path))
    assert (msg.width, msg.height, msg.step, msg.encoding) == (64, 48, row + 13, encoding)
    frame = decode_message(msg, 0)
    assert frame.error is None and frame.image.shape == (48, 64, 3)
    error = np.abs(frame.image.astype(int) - small_bgr.astype(int)).mean()
    if encoding in ("rgb8", "bgr8"):
        assert error == 0
    elif encoding == "mono8":
        assert np.array_equal(frame.image[..., 0], layout) and np.array_equal(frame.image[..., 2], layout)
    else:
        assert error < 12, f"{encoding}: mean abs error {error:.1f}"
    if encoding.startswith("bayer_"):
        # The right pattern must beat every wrong reading of the same mosaic.
        for other in ("bayer_rggb8", "bayer_bggr8", "bayer_gbrg8", "bayer_grbg8"):
            if other != encoding:
                wrong = raw_to_bgr(layout.tobytes(), 64, 48, other)
                assert np.abs(wrong.astype(int) - small_bgr.astype(int)).mean() > error


def test_ns_split_and_join_round_trip():
    from unified_net.io.log_reader import join_ns, split_ns

    for t in (0, 1, 999_999_999, 1_000_000_000, T0, T0 + 123_456_789, 2**63 - 1, -1, -1_500_000_000):
        sec, nsec = split_ns(t)
        assert (sec, nsec) == (t // 10**9, t % 10**9) and 0 <= nsec < 10**9 and type(sec) is type(nsec) is int
        assert join_ns(sec, nsec) == t
    assert split_ns(np.int64(T0 + 5)) == (T0 // 10**9, 5) and join_ns(np.int64(3), np.uint32(7)) == 3_000_000_007


def test_raw_image_errors_name_the_problem():
    with pytest.raises(ValueError, match="unsupported raw encoding '32FC1'"):
        raw_to_bgr(b"\0" * 16, 2, 2, "32FC1")
    with pytest.raises(ValueError, match="needs 12 bytes, got 11"):
        raw_to_bgr(b"\0" * 11, 2, 2, "rgb8")


@pytest.mark.parametrize("message_encoding", ["protobuf", "json"])
def test_foxglove_images_and_topic_choice(tmp_path, jpegs, small_bgr, message_encoding):
    path = tmp_path / "fox.mcap"
    with Ros2ImageWriter(path) as w:
        for i in range(3):
            t = T0 + i * 33 * MS
            w.write_foxglove_compressed("/front", t, jpegs[i], log_time_ns=t + 1, encoding=message_encoding)
            w.write_foxglove_raw("/rear", t + 5, small_bgr, "bgr8", log_time_ns=t + 6, step=64 * 3 + 4, message_encoding=message_encoding)
            w.write_json("/status", t, {"ok": True}, "robot.Status")
    reader = McapImageReader(path)
    assert reader.image_topics() == ["/front", "/rear"]
    msgs = list(reader)
    assert [m.topic for m in msgs] == ["/front", "/rear"] * 3
    assert [m.stamp_ns for m in msgs[:2]] == [T0, T0 + 5]
    assert msgs[0].data == jpegs[0]
    rear = decode_message(msgs[1], 0)
    assert np.array_equal(rear.image, small_bgr) and rear.encoded is None
    picked = list(McapImageReader(path, topics=["/rear"]))
    assert len(picked) == 3 and {m.topic for m in picked} == {"/rear"}


def test_unknown_topic_lists_image_topics(tmp_path, jpegs):
    path = tmp_path / "cam.mcap"
    with Ros2ImageWriter(path) as w:
        w.write_compressed("/cam", T0, jpegs[0])
    with pytest.raises(NoImageTopicError, match=r"no image topic /front; image topics: /cam"):
        McapImageReader(path, topics=["/front"])


def test_real_rosbag2_recordings_give_the_topic_list(shared_data):
    files = sorted((shared_data / "mcap").glob("*.mcap"))
    assert len(files) == 4
    for path in files:
        with pytest.raises(NoImageTopicError) as err:
            list(McapImageReader(path))
        message = str(err.value)
        assert str(path) in message and "no image topic" in message
        # Every channel appears with its schema name.
        assert "(" in message.split("topics found:")[1]
    talker = str(shared_data / "mcap" / "rosbag2__talker.mcap")
    with pytest.raises(NoImageTopicError, match=r"/rosout \(rcl_interfaces/msg/Log\)"):
        McapImageReader(talker)


def test_not_an_mcap_file(tmp_path):
    path = tmp_path / "notes.mcap"
    path.write_bytes(b"this is not a recording")
    with pytest.raises(McapReadError, match="notes.mcap: not an MCAP file"):
        McapImageReader(path)
    with pytest.raises(FileNotFoundError, match="missing.mcap"):
        McapImageReader(tmp_path / "missing.mcap")


def test_cut_off_recording_yields_complete_messages(tmp_path, jpegs, caplog):
    path = tmp_path / "full.mcap"
    with Ros2ImageWriter(path, chunk_size=150_000) as w:  # about one JPEG per chunk
        for i in range(12):
            w.write_compressed("/cam", T0 + i * 33 * MS, jpegs[i % len(jpegs)])
    full = list(McapImageReader(path))
    data = path.read_bytes()
    cut = tmp_path / "cut.mcap"
    cut.write_bytes(data[: int(len(data) * 0.6)])  # robot lost power mid-chunk
    reader = McapImageReader(cut)
    with caplog.at_level(logging.WARNING):
        got = list(reader)
    assert 3 <= len(got) < len(full)
    assert [m.data for m in got] == [m.data for m in full[: len(got)]]
    assert reader.lost is not None and "bytes" in reader.lost and "% of the file" in reader.lost
    assert any("recording cut off" in r.getMessage() for r in caplog.records)


def test_channel_without_decoder_is_skipped_not_fatal(tmp_path, jpegs):
    path = tmp_path / "mixed.mcap"
    # An image schema in a dialect mcap_ros2 cannot decode, and a non-image channel in an
    # encoding nobody decodes: neither may stop the good topic.
    idl = Schema(id=1, name="sensor_msgs/msg/CompressedImage", encoding="ros2idl", data=b"module sensor_msgs { };")
    odom = Schema(id=2, name="robot.Odometry", encoding="", data=b"")
    with Ros2ImageWriter(path) as w:
        w.write_record(idl, Channel(id=1, topic="/idl_cam", message_encoding="cdr", schema_id=1, metadata={}), Message(1, T0, b"\x00\x01", T0, 0))
        w.write_record(odom, Channel(id=2, topic="/odom", message_encoding="cbor", schema_id=2, metadata={}), Message(2, T0, b"\xa0", T0, 0))
        w.write_compressed("/cam", T0 + 1, jpegs[0])
    reader = McapImageReader(path)
    assert reader.image_topics() == ["/cam", "/idl_cam"]
    msgs = list(reader)
    assert [m.topic for m in msgs] == ["/cam"]
    assert list(reader.skipped.values()) == [1] and "no decoder for /idl_cam" in next(iter(reader.skipped))
