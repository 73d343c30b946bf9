"""`unified-net infer` end to end: a real MCAP log (real frames), the tiny model (configs/tiny.yaml,
seeded random weights, heads scaled so that the parser finds detections), the real torch
runner and parser, and the .rrd / .jsonl / .mcap outputs read back with their own readers."""

from __future__ import annotations

import argparse
import json
import signal
import sys
import time

import cv2
import numpy as np
import pytest
import rerun.chunk as rrc
from foxglove_schemas_protobuf.ImageAnnotations_pb2 import ImageAnnotations
from mcap.reader import make_reader

from unified_net.cli import infer
from unified_net.cli import main as cli
from unified_net.core.signals import interruptible
from unified_net.decode.parser import FrameParser
from unified_net.io.image_sources import ImageSource
from unified_net.io.mcap_io import NoImageTopicError, Ros2ImageWriter
from unified_net.io.mcap_results import annotations_topic
from unified_net.io.rerun_log import topic_root
from unified_net.model.checkpoint import default_model_path, load_model
from unified_net.runtime import infer as pipeline
from unified_net.runtime.runners import TorchRunner

T0 = 1_700_000_000_000_000_000
MS = 1_000_000
CAM = "/head/image/compressed"
SIDE = "/side/image_raw"


@pytest.fixture(scope="module")
def log_mcap(tmp_path_factory, shared_data):
    """5 JPEG frames + 1 corrupt one on CAM, 2 small raw frames on SIDE."""
    jpegs = [p.read_bytes() for p in sorted((shared_data / "frames").glob("*.jpg"))]
    side = cv2.resize(cv2.imread(str(shared_data / "frames" / "frame2146.jpg")), (160, 96))
    path = tmp_path_factory.mktemp("log") / "match.mcap"
    with Ros2ImageWriter(path) as w:
        for i in range(6):
            t = T0 + i * 100 * MS
            w.write_compressed(CAM, t, b"\xff\xd8\xff garbage" if i == 2 else jpegs[i % 5], log_time_ns=t + 2 * MS)
            if i % 3 == 0:
                w.write_raw(SIDE, t + 10 * MS, side, "bgr8", log_time_ns=t + 12 * MS)
    return path


def parse_args(argv: list[str]) -> argparse.Namespace:
    p = argparse.ArgumentParser()
    infer.add_arguments(p)
    return p.parse_args(argv + ["--no-progress"])


def rrd_rows(path, entity: str) -> list[dict]:
    rows = []
    for chunk in rrc.RrdReader(path).stream():
        if chunk.entity_path == entity and not chunk.is_static:
            batch = chunk.to_record_batch()
            names = [n for n in batch.schema.names if n not in ("rerun.controls.RowId", "capture_time", "log_time")]
            rows += [{n: batch.column(n)[i].as_py() for n in names} for i in range(chunk.num_rows)]
    return sorted(rows, key=lambda r: r["frame"])


def test_infer_writes_rrd_jsonl_and_mcap(tmp_path, tiny_ckpt, log_mcap, capsys):
    out = tmp_path / "out"
    args = parse_args([str(log_mcap), "--model", str(tiny_ckpt), "--rrd", str(out / "m.rrd"), "--jsonl", str(out / "m.jsonl"), "--mcap-out", str(out / "m.mcap")])
    assert infer.run(args) == 0
    report = capsys.readouterr().err
    assert "frames read 8, decoded 7, processed 7" in report and "skipped 1: corrupt jpeg image" in report
    assert sorted(p.name for p in out.iterdir()) == ["m.jsonl", "m.mcap", "m.rrd"]  # no partial files left

    lines = [json.loads(line) for line in (out / "m.jsonl").read_text().splitlines()]
    assert [(d["topic"], d["frame"]) for d in lines] == [(CAM, 0), (SIDE, 0), (CAM, 1), (CAM, 3), (SIDE, 1), (CAM, 4), (CAM, 5)]
    assert lines[0]["stamp_ns"] == T0 and lines[0]["capture_time"] == "2023-11-14T22:13:20.000000000Z"
    assert lines[1]["width"] == 160 and lines[0]["width"] == 640
    assert sum(len(d["detections"]) for d in lines) > 0, "the scaled tiny model should give detections"

    # The JSON results are the parser's on the same image: the pipeline only plumbs them.
    model, cfg = load_model(tiny_ckpt)
    short = cfg.model.input.test_short_side
    sf = next(iter(ImageSource(log_mcap, topics=[CAM], short_side=short)))
    assert (sf.reduction, sf.image.shape) == (2, (180, 320, 3))  # 640x360 onto a 256x128 input: decoded at half size, as infer does
    x, lb = pipeline.network_input(sf, short)
    direct = FrameParser(cfg.tasks).parse(TorchRunner(model)(x), [lb])[0]
    assert lines[0]["detections"] == [d.to_dict() for d in direct.detections]

    # rerun: detections where the JSON says, per frame, one image row per processed frame.
    root = topic_root(CAM)
    points = rrd_rows(out / "m.rrd", f"{root}/ball_goal")
    cam_lines = [d for d in lines if d["topic"] == CAM]
    assert [r["frame"] for r in points] == [d["frame"] for d in cam_lines]
    for row, d in zip(points, cam_lines):
        got = np.array(row["Points2D:positions"] or np.zeros((0, 2))).reshape(-1, 2)
        assert np.allclose(got, [[det["x"], det["y"]] for det in d["detections"]] or np.zeros((0, 2)), atol=0.01)
    assert len(rrd_rows(out / "m.rrd", f"{topic_root(SIDE)}/image")) == 2

    # MCAP out: the camera messages copied verbatim, annotations stamped like their images.
    src = {(c.topic, m.log_time): m.data for _, c, m in make_reader(open(log_mcap, "rb")).iter_messages()}
    copied, annotations = 0, []
    for schema, channel, message in make_reader(open(out / "m.mcap", "rb")).iter_messages():
        if channel.topic in (CAM, SIDE):
            assert message.data == src[(channel.topic, message.log_time)]
            copied += 1
        elif channel.topic == annotations_topic(CAM):
            assert schema.name == "foxglove.ImageAnnotations"
            annotations.append(ImageAnnotations.FromString(message.data))
    assert copied == 7 and len(annotations) == 5
    for ann, d in zip(annotations, cam_lines):
        assert all(c.timestamp.seconds * 10**9 + c.timestamp.nanos == d["stamp_ns"] for c in ann.circles)
        assert len(ann.circles) == len(d["detections"])
        assert [(round(c.position.x, 2), round(c.position.y, 2)) for c in ann.circles] == [(det["x"], det["y"]) for det in d["detections"]]


class Collect:
    """A FrameWriter that keeps every frame's results."""

    def __init__(self):
        self.frames = []

    def log(self, source, frame, timings_ms):
        self.frames.append(frame.to_dict())

    def close(self):
        pass


def test_both_schedules_give_the_same_results_and_lock_step_keeps_the_network_alone(tiny_ckpt, log_mcap):
    model, cfg = load_model(tiny_ckpt)
    results = {}
    for overlap in (True, False):
        spans = {"network": [], "parse": [], "read": [], "write": []}

        def timed(kind, fn):
            def wrapped(*args, **kwargs):
                t0 = time.perf_counter()
                try:
                    return fn(*args, **kwargs)
                finally:
                    spans[kind].append((t0, time.perf_counter()))  # noqa: B023  (used within the same turn)

            return wrapped

        def frames():
            it = iter(ImageSource(log_mcap))
            while (sf := timed("read", lambda: next(it, None))()) is not None:
                yield sf

        runner = TorchRunner(model, threads=1)
        slow_runner = timed("network", lambda x: (time.sleep(0.02), runner(x))[1])  # noqa: B023  (room for overlaps to show)
        parser = FrameParser(cfg.tasks)
        parser.parse = timed("parse", parser.parse)
        writer = Collect()
        writer.log = timed("write", writer.log)
        summary = pipeline.run_pipeline(frames(), slow_runner, parser, [writer], short_side=cfg.model.input.test_short_side, progress=False, overlap=overlap)
        assert (summary.read, summary.decoded, summary.processed) == (8, 7, 7)
        results[overlap] = writer.frames
        if not overlap:
            assert len(spans["network"]) == 7
            for a, b in spans["network"]:
                assert not any(s < b and a < e for s, e in spans["parse"] + spans["read"] + spans["write"]), "side work ran during a network call"
    assert results[True] == results[False]


def test_interrupt_keeps_valid_outputs_of_frames_done(tmp_path, tiny_ckpt, log_mcap):
    out = tmp_path / "out"
    args = parse_args([str(log_mcap), "--model", str(tiny_ckpt), "--rrd", str(out / "m.rrd"), "--jsonl", str(out / "m.jsonl")])

    def ctrl_c(n: int) -> None:
        if n == 2:  # a real SIGINT, as a terminal sends on Ctrl-C
            signal.raise_signal(signal.SIGINT)

    # As the CLI runs it: inside interruptible(), so the SIGINT handler is set even where the
    # test process started with SIGINT ignored (a shell's background job).
    with interruptible():
        summary = infer.infer(args, on_frame=ctrl_c)
    assert summary.interrupted and 2 <= summary.processed < 7
    assert sorted(p.name for p in out.iterdir()) == ["m.jsonl", "m.rrd"]
    lines = [json.loads(line) for line in (out / "m.jsonl").read_text().splitlines()]
    assert len(lines) == summary.processed
    images = rrd_rows(out / "m.rrd", f"{topic_root(CAM)}/image") + rrd_rows(out / "m.rrd", f"{topic_root(SIDE)}/image")
    assert len(images) == summary.processed


def test_failure_in_the_reader_thread_removes_partial_outputs(tmp_path, tiny_ckpt, log_mcap):
    cut = tmp_path / "cut.mcap"
    cut.write_bytes(log_mcap.read_bytes()[:40])  # a summary-less stub: found to be imageless while reading
    out = tmp_path / "out"
    args = parse_args([str(cut), "--model", str(tiny_ckpt), "--jsonl", str(out / "m.jsonl")])
    with pytest.raises(NoImageTopicError, match="no image topic"):
        infer.infer(args)
    assert not out.exists()  # nor the folder made for it


def test_cli_reports_real_rosbag_without_images(shared_data, tiny_ckpt, capsys):
    path = shared_data / "mcap" / "rosbag2__talker.mcap"
    assert cli.main(["infer", str(path), "--model", str(tiny_ckpt)]) == 2
    err = capsys.readouterr().err
    assert "no image topic" in err and "/rosout (rcl_interfaces/msg/Log)" in err and "Traceback" not in err


def test_cli_without_default_model_says_what_to_do(log_mcap, capsys, tmp_path, monkeypatch):
    import unified_net.model.checkpoint as checkpoint

    monkeypatch.setattr(checkpoint, "DEFAULT_MODEL", tmp_path / "not_shipped.safetensors")  # a checkout without weights
    with pytest.raises(ValueError):
        default_model_path()
    assert cli.main(["infer", str(log_mcap)]) == 2
    assert "--model" in capsys.readouterr().err


@pytest.fixture(scope="module")
def tiny_onnx(tmp_path_factory, tiny_ckpt):
    from unified_net.export.onnx_export import export_onnx

    model, cfg = load_model(tiny_ckpt)
    path = tmp_path_factory.mktemp("onnx") / "tiny.onnx"
    export_onnx(model, cfg, path, check=False, log=lambda *a: None)
    return path


def test_onnx_backend_gives_the_torch_results(tmp_path, tiny_ckpt, tiny_onnx, log_mcap):
    results = {}
    for name, model in (("torch", tiny_ckpt), ("onnx", tiny_onnx)):
        args = parse_args([str(log_mcap), "--model", str(model), "--jsonl", str(tmp_path / f"{name}.jsonl")])
        assert infer.run(args) == 0
        results[name] = [json.loads(line) for line in (tmp_path / f"{name}.jsonl").read_text().splitlines()]
    assert len(results["onnx"]) == len(results["torch"]) == 7
    for a, b in zip(results["torch"], results["onnx"]):
        assert (a["topic"], a["frame"]) == (b["topic"], b["frame"])
        pa = {(d["class"], round(d["x"]), round(d["y"])) for d in a["detections"]}
        pb = {(d["class"], round(d["x"]), round(d["y"])) for d in b["detections"]}
        assert len(pa ^ pb) <= max(1, len(pa) // 10), (pa ^ pb)


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="the allocator setting is glibc's")
def test_freed_memory_reuse_is_applied_on_linux():
    from unified_net.core.memory import reuse_freed_memory

    assert reuse_freed_memory() is True
    assert np.ones((1024, 1024), np.float32).sum() == 1024 * 1024  # big blocks still allocate and work


def test_mcap_out_keeps_the_other_topics_and_draws_the_segmentation_layer(tmp_path, repo_root, capsys):
    """--keep-topics copies CameraInfo, TF and the ground truth beside the annotations, so the
    annotated file is itself a recording with geometry; the segmentation is a PNG layer of the
    image's size on <topic>/segmentation; without --mcap-out, or from a folder, it is refused."""
    from mcap.reader import make_reader

    from unified_net.cli.main import main

    log = repo_root / "logs" / "sample_match.mcap"
    kept, plain = tmp_path / "kept.mcap", tmp_path / "plain.mcap"
    common = ["--end", "0.5", "--threads", "1", "--no-progress", "--no-track"]
    assert main(["infer", str(log), "--mcap-out", str(kept), "--keep-topics", *common]) == 0
    assert main(["infer", str(log), "--mcap-out", str(plain), *common]) == 0

    def topics(path):
        with open(path, "rb") as f:
            summary = make_reader(f).get_summary()
            return {c.topic: summary.statistics.channel_message_counts.get(c.id, 0) for c in summary.channels.values()}

    with open(log, "rb") as f:
        summary = make_reader(f).get_summary()
        source = {c.topic: summary.statistics.channel_message_counts[c.id] for c in summary.channels.values()}
    image = "/camera/image_raw/compressed"
    got, base = topics(kept), topics(plain)
    assert set(base) == {image, f"{image}/annotations", f"{image}/segmentation"}
    for topic, count in source.items():
        if topic != image:
            assert got[topic] == count, topic  # every message of the other topics, not only the window's
    with open(kept, "rb") as f:
        pngs = [m.data for _, c, m in make_reader(f).iter_messages(topics=[f"{image}/segmentation"])]
    from foxglove_schemas_protobuf.CompressedImage_pb2 import CompressedImage

    layer = CompressedImage()
    layer.ParseFromString(pngs[0])
    decoded = cv2.imdecode(np.frombuffer(layer.data, np.uint8), cv2.IMREAD_UNCHANGED)
    assert layer.format == "png" and decoded.shape == (480, 640, 4) and len(np.unique(decoded[..., 3])) == 2  # transparent background
    # The annotated file is a recording of its own: infer finds the camera geometry in it.
    out = tmp_path / "again.jsonl"
    assert main(["infer", str(kept), "--jsonl", str(out), *common]) == 0
    assert any("ground" in d for line in out.read_text().splitlines() for d in json.loads(line)["detections"])
    capsys.readouterr()
    assert main(["infer", str(log), "--jsonl", str(tmp_path / "x.jsonl"), "--keep-topics", *common]) == 2
    assert "give --mcap-out too" in capsys.readouterr().err
    assert main(["infer", str(repo_root / "tests"), "--mcap-out", str(tmp_path / "y.mcap"), "--keep-topics", *common]) == 2
    assert "not one" in capsys.readouterr().err
