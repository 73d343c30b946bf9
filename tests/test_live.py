"""Live input and live viewers (issue 33 items 2 and 3), against real streams and real clients:
an MJPEG stream served over HTTP on 127.0.0.1 by the test, `infer URL` reading it with OpenCV's
FFmpeg backend, rerun's own client saving the served recording, and a WebSocket client
speaking the Foxglove WebSocket protocol."""

from __future__ import annotations

import json
import os
import signal
import struct
import subprocess
import sys
import threading
import time
from pathlib import Path

import cv2
import pytest

sys.path.insert(0, str(Path(__file__).parent))
from live_streams import free_port, mjpeg_stream  # noqa: E402

from unified_net.cli import infer as infer_cli  # noqa: E402
from unified_net.cli.main import build_parser, main  # noqa: E402
from unified_net.io.live_source import DROPPED, LiveSource, is_stream_url  # noqa: E402

REPO = Path(__file__).resolve().parents[1]
ENV = {**os.environ, "PYTHONPATH": str(REPO), "OMP_NUM_THREADS": "1"}


@pytest.fixture(scope="module")
def jpegs(shared_data) -> list[bytes]:
    """Real camera frames (640x360 JPEGs) to stream."""
    files = sorted((shared_data / "frames").glob("*.jpg"))[:8]
    assert files, "no frames in ../shared/data/frames"
    return [f.read_bytes() for f in files]


def infer_process(args: list[str]) -> subprocess.Popen:
    return subprocess.Popen([sys.executable, "-m", "unified_net", "infer", *args], cwd=REPO, env=ENV, stderr=subprocess.PIPE, text=True)


def stderr_lines(proc: subprocess.Popen) -> list[str]:
    """The process's stderr, collected by a thread (read it after the process ended)."""
    lines: list[str] = []
    threading.Thread(target=lambda: lines.extend(iter(proc.stderr.readline, "")), daemon=True).start()
    return lines


def staged_lines(out: Path) -> int:
    """Lines written so far into the staged temporary of the JSONL output `out`."""
    return sum(len(p.read_text().splitlines()) for p in out.parent.glob(f".{out.stem}.*.tmp{out.suffix}"))


def wait_for(condition, timeout: float, what: str) -> None:
    deadline = time.monotonic() + timeout
    while not condition():
        assert time.monotonic() < deadline, f"timed out waiting for {what}"
        time.sleep(0.1)


def test_stream_urls_and_flag_errors(tmp_path, tiny_ckpt, capsys):
    assert is_stream_url("rtsp://robot:8554/cam") and is_stream_url("http://10.0.0.2/stream.mjpg") and is_stream_url("udp://@:5000")
    assert not is_stream_url("logs/sample_match.mcap") and not is_stream_url("file:///x.mp4")
    args = build_parser().parse_args(["infer", "http://127.0.0.1:1/stream"])
    assert args.input == "http://127.0.0.1:1/stream"  # kept as text: a Path would fold the "//"
    cases = [
        (["infer", "--camera", "0", str(tmp_path)], "--camera 0 reads a live camera: give no input as well"),
        (["infer"], "no input: give a log"),
        (["infer", "http://127.0.0.1:1/stream", "--start", "2"], "--start only apply to recordings"),
    ]
    for argv, message in cases:
        assert main(argv) == 2
        err = capsys.readouterr().err
        assert message in err and err.count("\n") == 1, err
    port = free_port()  # nothing listens there: one line naming the URL
    assert main(["infer", f"http://127.0.0.1:{port}/stream", "--model", str(tiny_ckpt)]) == 2
    err = capsys.readouterr().err
    assert f"error: http://127.0.0.1:{port}/stream: OpenCV cannot open this stream" in err
    for argv in (["infer", str(tmp_path), "--foxglove", "70000"], ["infer", str(tmp_path), "--rerun-serve", "0"], ["infer", "--camera", "x"]):
        with pytest.raises(SystemExit):
            build_parser().parse_args(argv)


def test_live_source_keeps_only_the_latest_frame(jpegs):
    """A consumer slower than the stream gets the newest frames; the rest are counted as dropped."""
    with mjpeg_stream(jpegs, fps=50, seconds=2.0) as stream:
        source = LiveSource(stream["url"])
        frames = []
        for sf in source:
            frames.append(sf)
            time.sleep(0.1)  # a network at 10 frames/s
    assert frames and frames[0].image.shape == (360, 640, 3)
    indexes = [f.index for f in frames]
    assert indexes == sorted(indexes) and len(set(indexes)) == len(indexes)
    assert source.captured == stream["sent"] > len(frames)
    assert source.dropped > 0 and source.captured == len(frames) + source.dropped + source.waited
    assert source.skipped[DROPPED] == source.dropped
    stamps = [f.stamp_ns for f in frames]
    assert stamps == sorted(stamps) and abs(stamps[-1] / 1e9 - time.time()) < 10  # wall-clock capture stamps


def test_infer_on_a_live_stream(tmp_path, tiny_ckpt, jpegs):
    """The real command on an MJPEG stream: JSONL and MCAP as for a file, drops reported when
    the network is slower than the stream, the run ends with the stream."""
    out, mcap = tmp_path / "live.jsonl", tmp_path / "live.mcap"
    with mjpeg_stream(jpegs, fps=60, seconds=120) as stream:

        def on_frame(n: int) -> None:
            if n >= 6:
                stream["stop"].set()  # the stream ends: infer stops after the frames in hand

        args = build_parser().parse_args(["infer", stream["url"], "--model", str(tiny_ckpt), "--jsonl", str(out), "--mcap-out", str(mcap), "--threads", "1", "--no-progress"])
        summary = infer_cli.infer(args, on_frame=on_frame)
    lines = [json.loads(line) for line in out.read_text().splitlines()]
    assert len(lines) == summary.processed >= 6 and not summary.interrupted
    assert summary.skipped[DROPPED] > 0  # 60 frames/s served, far faster than the network
    assert any("frames captured" in n and "dropped" in n for n in summary.notes)
    assert all(line["image_id"].startswith("camera#") and line["width"] == 640 and line["stamp_ns"] > 0 for line in lines)
    frame_numbers = [int(line["image_id"].split("#")[1]) for line in lines]
    assert frame_numbers == sorted(frame_numbers) and frame_numbers[-1] - frame_numbers[0] > len(lines)  # gaps: the dropped frames
    from unified_net.io.log_files import open_log

    assert sum(1 for _ in open_log(mcap)) == len(lines)  # the images, readable as a log again


def test_sigterm_mid_stream_keeps_the_lines(tmp_path, tiny_ckpt, jpegs):
    out = tmp_path / "live.jsonl"
    with mjpeg_stream(jpegs, fps=30, seconds=120) as stream:
        proc = infer_process([stream["url"], "--model", str(tiny_ckpt), "--jsonl", str(out), "--threads", "1", "--no-progress"])
        err = stderr_lines(proc)
        try:
            wait_for(lambda: staged_lines(out) >= 3 or proc.poll() is not None, 90, "three JSON lines")
            seen = staged_lines(out)
            proc.send_signal(signal.SIGTERM)
            assert proc.wait(timeout=30) == 128 + signal.SIGTERM, "".join(err)
        finally:
            proc.kill()
    time.sleep(0.2)
    lines = out.read_text().splitlines()
    assert len(lines) >= seen >= 3 and all(json.loads(line)["image_id"].startswith("camera#") for line in lines)
    text = "".join(err)
    assert "interrupted: outputs hold the frames processed so far" in text and "frames captured" in text, text
    assert not list(tmp_path.glob(".*.tmp*"))  # no temporaries left behind


def test_rerun_serve_read_back_by_rerun(tmp_path, tiny_ckpt, jpegs):
    """--rerun-serve: rerun's own client connects while frames arrive and saves what it receives."""
    from rerun.chunk import RrdReader

    out, got, port = tmp_path / "live.jsonl", tmp_path / "received.rrd", free_port()
    rerun_bin = Path(sys.executable).with_name("rerun")
    with mjpeg_stream(jpegs, fps=30, seconds=120) as stream:
        proc = infer_process([stream["url"], "--model", str(tiny_ckpt), "--jsonl", str(out), "--threads", "1", "--no-progress",
                              "--rerun-serve", str(port), "--viewer-host", "127.0.0.1"])  # fmt: skip
        err = stderr_lines(proc)
        client = None
        try:
            wait_for(lambda: any("rerun: serving live at" in line for line in err) or proc.poll() is not None, 90, "the rerun server")
            url = f"rerun+http://127.0.0.1:{port}/proxy"
            assert any(url in line for line in err), "".join(err)
            client = subprocess.Popen([str(rerun_bin), url, "--save", str(got), "--port", str(free_port())], stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, start_new_session=True)
            wait_for(lambda: staged_lines(out) >= 4 or proc.poll() is not None, 90, "four frames")
            time.sleep(1.0)
        finally:
            proc.send_signal(signal.SIGTERM)
            proc.wait(timeout=30)
            if client is not None:
                time.sleep(1.0)
                os.killpg(client.pid, signal.SIGINT)  # the `rerun` script is a wrapper: its whole group
                try:
                    client.wait(timeout=20)
                except subprocess.TimeoutExpired:
                    os.killpg(client.pid, signal.SIGKILL)
    rows: dict[str, int] = {}
    for chunk in RrdReader(str(got)).stream():
        rows[str(chunk.entity_path)] = rows.get(str(chunk.entity_path), 0) + chunk.num_rows
    assert rows.get("/camera/image", 0) >= 4, rows  # the camera frames, live
    assert any(path.startswith("/camera/") and path != "/camera/image" for path in rows), rows  # the overlays
    assert any(path.startswith("/timing/") for path in rows), rows


def test_foxglove_websocket_client(tmp_path, tiny_ckpt, jpegs):
    """--foxglove: a client speaking the Foxglove WebSocket protocol subscribes to the channels and
    decodes the image and its annotations (Foxglove's protobuf schemas)."""
    from foxglove_schemas_protobuf.CompressedImage_pb2 import CompressedImage
    from foxglove_schemas_protobuf.ImageAnnotations_pb2 import ImageAnnotations
    from websockets.sync.client import connect

    with mjpeg_stream(jpegs, fps=30, seconds=120) as stream:
        proc = infer_process([stream["url"], "--model", str(tiny_ckpt), "--threads", "1", "--no-progress", "--foxglove", "0", "--viewer-host", "127.0.0.1"])
        err = stderr_lines(proc)
        decoded: dict[str, object] = {}
        try:
            wait_for(lambda: any("foxglove: serving live at ws://" in line for line in err) or proc.poll() is not None, 90, "the Foxglove server")
            uri = next(line for line in err if "foxglove: serving live at" in line).split("serving live at ")[1].split()[0]
            # The SDK's server speaks the Foxglove WebSocket protocol as "foxglove.sdk.v1" (the
            # Foxglove app's current name for it; the older "foxglove.websocket.v1" is refused).
            with connect(uri, subprotocols=["foxglove.sdk.v1"], open_timeout=20) as ws:
                assert ws.subprotocol == "foxglove.sdk.v1"
                channels, subscribed = {}, {}
                deadline = time.monotonic() + 40
                while len(decoded) < 2 and time.monotonic() < deadline:
                    msg = ws.recv(timeout=30)
                    if isinstance(msg, str):
                        op = json.loads(msg)
                        if op["op"] == "advertise":
                            new = [c for c in op["channels"] if c["id"] not in channels]
                            for c in new:
                                channels[c["id"]] = c
                                subscribed[len(subscribed) + 1] = c
                            ws.send(json.dumps({"op": "subscribe", "subscriptions": [{"id": s, "channelId": c["id"]} for s, c in subscribed.items() if c in new]}))
                        continue
                    assert msg[0] == 0x01  # MessageData: opcode, subscription id, log time, payload
                    sub_id, log_time = struct.unpack_from("<IQ", msg, 1)
                    channel, payload = subscribed[sub_id], msg[13:]
                    assert channel["encoding"] == "protobuf" and log_time > 0
                    if channel["schemaName"] == "foxglove.ImageAnnotations":
                        decoded["annotations"] = ImageAnnotations.FromString(payload)
                    elif channel["schemaName"] == "foxglove.CompressedImage":
                        decoded["image"] = CompressedImage.FromString(payload)
        finally:
            proc.send_signal(signal.SIGTERM)
            proc.wait(timeout=30)
    assert set(decoded) == {"annotations", "image"}, "".join(err)
    topics = {c["topic"] for c in channels.values()}
    assert {"camera", "camera/annotations"} <= topics, topics
    image = cv2.imdecode(__import__("numpy").frombuffer(decoded["image"].data, "uint8"), cv2.IMREAD_COLOR)
    assert decoded["image"].format == "jpeg" and image.shape == (360, 640, 3)
    ann = decoded["annotations"]
    assert len(ann.circles) == len(ann.texts) > 0  # the tiny model's detections, a circle and a label each


def test_field_scene_of_ground_positions():
    from unified_net.core.results import Detection, Detections, Frame
    from unified_net.io.foxglove_live import field_scene
    from unified_net.synth.field import league_spec

    frame = Frame(image_id="x", width=640, height=480, results={"ball_goal": Detections(items=(Detection("ball", 0.9, 10, 20, ground=(1.5, -0.5)), Detection("goalpost", 0.8, 5, 5)))})
    assert field_scene(Frame(image_id="x", width=640, height=480), 1) is None
    scene = field_scene(frame, 2_000_000_001, league_spec("kid"))
    (entity,) = scene.entities
    assert entity.frame_id == "field" and entity.timestamp.seconds == 2 and entity.timestamp.nanos == 1
    assert [(s.pose.position.x, s.pose.position.y) for s in entity.spheres] == [(1.5, -0.5)]  # only the one placed on the ground
    assert len(entity.lines) > 10  # the field's lines
