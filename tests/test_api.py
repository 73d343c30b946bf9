"""The Python API (unified_net.load -> Network.predict / predict_log): real models, real images
and logs, compared with what `unified-net infer` writes."""

from __future__ import annotations

import json
import os
import re
import subprocess
import sys
from dataclasses import replace

import cv2
import numpy as np
import pytest

import unified_net
from unified_net import api
from unified_net.cli import main as cli
from unified_net.core.vocab import DETECTION_CLASSES
from unified_net.io.geometry import GroundCamera
from unified_net.io.image_sources import ImageSource
from unified_net.io.mcap_io import Ros2ImageWriter
from unified_net.model.checkpoint import CheckpointError

SAMPLE_LOG = "logs/sample_match.mcap"
T0 = 1_700_000_000_000_000_000
MS = 1_000_000


@pytest.fixture(scope="module")
def tiny(tiny_ckpt):
    return unified_net.load(tiny_ckpt, threads=1)


@pytest.fixture(scope="module")
def frame_files(shared_data):
    """Real frames of two sizes: 640x360 JPEGs and 800x600 PNGs."""
    files = sorted((shared_data / "frames").glob("*.jpg"))[:3] + sorted((shared_data / "frames").glob("*.png"))[:2]
    assert len(files) == 5
    return files


def readme_example(repo_root) -> str:
    """The first python code block of the README's "Python API" section."""
    text = (repo_root / "README.md").read_text()
    section = text.split("\n## Python API\n", 1)[1].split("\n## ", 1)[0]
    return re.search(r"```python\n(.*?)```", section, re.S).group(1)


def test_the_readme_example_runs_as_written(repo_root, shared_data, capsys, monkeypatch):
    code = readme_example(repo_root)
    assert 8 <= len(code.strip().splitlines()) <= 12, "the README promises a ten-line example"
    monkeypatch.chdir(repo_root)  # its paths are relative to the checkout, as a user in it types them
    exec(compile(code, "README.md", "exec"), {})
    out = capsys.readouterr().out.splitlines()
    # The shipped model finds things on the real frame, and on the sample match with ground
    # positions from the log's geometry.
    assert any(line.split()[0] in DETECTION_CLASSES for line in out if not line.startswith("{")), out
    lines = [json.loads(line) for line in out if line.startswith("{")]
    assert lines and all(line["topic"] == "/camera/image_raw/compressed" for line in lines)
    assert any("ground" in d for line in lines for d in line["detections"])


def test_path_array_and_list_give_the_same_frames(tiny, frame_files):
    images = [cv2.imread(str(p)) for p in frame_files]
    by_path = [tiny.predict(p).to_dict() for p in frame_files]
    by_array = [tiny.predict(image).to_dict() for image in images]
    assert sum(len(d["detections"]) for d in by_path) > 0, "no detections: the comparison would be empty"
    for p, a, file in zip(by_path, by_array, frame_files):
        assert p.pop("image_id") == file.name and a.pop("image_id") == ""
        assert p == a
        assert (p["width"], p["height"]) == tuple(cv2.imread(str(file)).shape[1::-1])  # original pixels
    # A list mixes paths and arrays of two sizes: batched per size, returned in the given order.
    mixed = [str(frame_files[0]), images[3], frame_files[1], images[4], images[2]]
    listed = tiny.predict(mixed, batch_size=2)
    assert isinstance(listed, list) and len(listed) == 5
    for frame, i in zip(listed, (0, 3, 1, 4, 2)):
        d = frame.to_dict()
        d.pop("image_id")
        assert d == by_array[i]


def run_infer_jsonl(tmp_path, log, *argv) -> list[str]:
    out = tmp_path / "infer.jsonl"
    assert cli.main(["infer", str(log), "--jsonl", str(out), "--threads", "1", "--no-progress", *argv]) == 0
    return out.read_text().splitlines()


def test_predict_log_gives_the_lines_of_infer_jsonl(tmp_path, repo_root):
    """The shipped model on the sample match (CameraInfo + TF: ground positions), every 15th frame."""
    net = unified_net.load(threads=1)
    frames = net.predict_log(repo_root / SAMPLE_LOG, every=15)
    got = [json.dumps(frame.to_dict()) for frame in frames]
    want = run_infer_jsonl(tmp_path, repo_root / SAMPLE_LOG, "--every", "15")
    assert len(got) == len(want) == 6
    assert got == want  # byte for byte
    first = json.loads(got[0])
    assert first["frame"] == 0 and first["ground_frame"] and any("ground" in d for d in first["detections"])
    assert not frames.skipped and not frames.notes


def test_predict_log_skips_what_infer_skips(tmp_path, tiny, tiny_ckpt, frame_files):
    """A log with a corrupt JPEG on one topic and raw frames on another, no geometry."""
    log = tmp_path / "match.mcap"
    jpegs = [p.read_bytes() for p in frame_files[:3]]
    with Ros2ImageWriter(log) as w:
        for i in range(4):
            t = T0 + i * 100 * MS
            w.write_compressed("/head/image/compressed", t, b"\xff\xd8\xff garbage" if i == 1 else jpegs[i % 3], log_time_ns=t + 2 * MS)
            if i % 2 == 0:
                w.write_raw("/side/image_raw", t + 10 * MS, cv2.resize(cv2.imread(str(frame_files[0])), (160, 96)), "bgr8", log_time_ns=t + 12 * MS)
    frames = tiny.predict_log(log)
    got = [json.dumps(frame.to_dict()) for frame in frames]
    assert got == run_infer_jsonl(tmp_path, log, "--model", str(tiny_ckpt))
    assert len(got) == 5 and sum(frames.skipped.values()) == 1
    assert any("pixels only" in note for note in frames.notes)
    # One topic, a window in seconds, every 2nd frame: as infer's flags.
    only = [f.to_dict() for f in tiny.predict_log(log, topics=["/head/image/compressed"], every=2, start=0.1)]
    assert [(d["topic"], d["frame"]) for d in only] == [("/head/image/compressed", 2)]


def test_a_camera_given_by_hand_places_detections_as_the_log_does(tiny, repo_root):
    """The sample match's CameraInfo and TF at two frames, as a GroundCamera: the ground
    positions predict_log gives from the log itself; predict(image, camera=) applies it."""
    frames = tiny.predict_log(repo_root / SAMPLE_LOG, every=45)
    logged = list(frames)
    projector, placed = frames.projector, 0
    for sf, frame in zip(ImageSource(repo_root / SAMPLE_LOG, every=45), logged, strict=True):
        view = projector.view(sf.topic, sf.message.frame_id, sf.stamp_ns)
        camera = GroundCamera(projector.camera(sf.topic, sf.stamp_ns), view.rotation, view.translation, view.ground_frame, projector.ball_radius)
        bare = frame.with_detections(lambda items: tuple(replace(d, ground=None) for d in items), ground_frame=None)
        assert camera.locate(bare).to_dict() == frame.to_dict()
        placed += sum(d.ground is not None for d in frame.detections)
        direct = tiny.predict(sf.image, camera=camera)
        assert direct.ground_frame == "map" and direct.to_dict() == camera.locate(tiny.predict(sf.image)).to_dict()
    assert placed > 0, "no detection on the ground: nothing compared"
    with pytest.raises(ValueError, match="image 0: image of 128x96 for a camera of 640x480"):
        tiny.predict(np.zeros((96, 128, 3), np.uint8), camera=camera)


def test_onnx_model_gives_frames_like_torch(tmp_path, tiny, tiny_ckpt, frame_files):
    onnx = tmp_path / "tiny.onnx"
    assert cli.main(["export", "--checkpoint", str(tiny_ckpt), "--out", str(onnx)]) == 0
    net = unified_net.load(onnx, threads=1)
    assert type(net.runner).__name__ == "OnnxRunner"
    for a, b in zip(net.predict(frame_files), tiny.predict(frame_files)):
        assert (a.width, a.height, a.image_id) == (b.width, b.height, b.image_id)
        pa = {(d.cls, round(d.x), round(d.y)) for d in a.detections}
        pb = {(d.cls, round(d.x), round(d.y)) for d in b.detections}
        assert len(pa ^ pb) <= max(1, len(pb) // 10), pa ^ pb
    assert sum(len(f.detections) for f in net.predict(frame_files)) > 0
    with pytest.raises(CheckpointError, match="tiny.onnx: backend torch needs a checkpoint"):
        unified_net.load(onnx, backend="torch")
    with pytest.raises(CheckpointError, match="tiny.pt: backend onnx needs an .onnx model"):
        unified_net.load(tiny_ckpt, backend="onnx")


def test_bad_inputs_are_errors_naming_them(tmp_path, tiny):
    with pytest.raises(FileNotFoundError, match="nowhere.jpg"):
        tiny.predict(tmp_path / "nowhere.jpg")
    text = tmp_path / "notes.jpg"
    text.write_text("not an image")
    with pytest.raises(ValueError, match="notes.jpg: not an image file"):
        tiny.predict([np.zeros((48, 64, 3), np.uint8), text])
    with pytest.raises(ValueError, match=r"image 1: expected an \(h, w, 3\) uint8 BGR array, got float32"):
        tiny.predict([np.zeros((48, 64, 3), np.uint8), np.zeros((48, 64, 3), np.float32)])
    with pytest.raises(ValueError, match="image 0: image of 1000x10: sides more than 8:1 apart"):
        tiny.predict(np.zeros((10, 1000, 3), np.uint8))
    with pytest.raises(FileNotFoundError, match="nowhere.mcap"):
        tiny.predict_log(tmp_path / "nowhere.mcap")
    with pytest.raises(ValueError, match="notes.jpg: not an MCAP file"):
        tiny.predict_log(text)
    with pytest.raises(ValueError, match="missing.pt"):
        unified_net.load(tmp_path / "missing.pt")
    with pytest.raises(ValueError, match="backend must be one of auto, torch, onnx"):
        unified_net.load(backend="cuda")
    grey = tiny.predict(np.full((96, 128), 128, np.uint8))  # a grey camera's frame is taken as it is
    assert (grey.width, grey.height) == (128, 96)


def test_importing_the_package_stays_cheap(repo_root):
    code = "import sys, unified_net; print(sorted(m for m in ('torch', 'onnxruntime', 'cv2', 'unified_net.api') if m in sys.modules))"
    out = subprocess.run([sys.executable, "-c", code], cwd=repo_root, env={**os.environ, "PYTHONPATH": str(repo_root)}, capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "[]", out.stdout + out.stderr
    assert unified_net.load is api.load and unified_net.Network is api.Network
    with pytest.raises(AttributeError, match="no attribute 'predict'"):
        _ = unified_net.predict
