"""The benchmark end to end on the tiny config beside the paper's PoseNet: every backend row,
every table column, the JSON rows, the targets. No times are asserted."""

from __future__ import annotations

import argparse
import json

import cv2
import numpy as np
import pytest
from toy_data import make_toy_samples

from unified_net.bench import inference as bench
from unified_net.bench import profile
from unified_net.io.mcap_io import Ros2ImageWriter
from unified_net.model.network import count_gmacs, inference_model

JSON_KEYS = {"model", "input", "backend", "threads", "params", "gmacs", "latency_ms", "fps"}
COLUMNS = ["Method", "Input", "Backbone", "Params", "GFLOPs", "Backend", "Threads", "Latency (ms)", "FPS", "GFLOP/s", "vs paper PoseNet"]


def _args(*argv: str) -> argparse.Namespace:
    parser = argparse.ArgumentParser()
    bench.add_arguments(parser)
    return parser.parse_args(list(argv))


@pytest.fixture
def toy_log(tmp_path):
    path = tmp_path / "match.mcap"
    with Ros2ImageWriter(path) as w:
        for i, s in enumerate(make_toy_samples(3, seed=2)):
            ok, jpeg = cv2.imencode(".jpg", s.image)
            assert ok
            w.write_compressed("/camera/image/compressed", 1_000_000_000 + i * 33_000_000, jpeg.tobytes())
    return path


def test_bench_tiny_beside_paper_posenet(tmp_path, toy_log, capsys):
    out = tmp_path / "bench.json"
    args = _args("--config", "configs/tiny.yaml", "--sizes", "160x128", "--threads", "1", "--runs", "2", "--warmup", "1", "--log", str(toy_log), "--json", str(out), "--synth", "2")
    assert bench.run(args) == 0
    text = capsys.readouterr().out
    header = next(line for line in text.splitlines() if line.startswith("| Method"))
    assert [c.strip() for c in header.strip("|").split("|")] == COLUMNS
    table = [line for line in text.splitlines() if line.startswith("| ") and not line.startswith("| Method")]
    assert all(line.count("|") == len(COLUMNS) + 1 for line in table)
    assert any(line.startswith("| paper PoseNet (as published) | 160x128 | resnet18 | 12.78 M") for line in table)
    rows = json.loads(out.read_text())
    assert all(set(r) == JSON_KEYS for r in rows)
    got = {(r["model"], r["backend"]) for r in rows}
    assert got == {("paper_pose", "torch"), ("paper_pose", "onnx"), ("tiny", "torch"), ("tiny", "onnx"), ("tiny", "onnx-int8"), ("tiny", "onnx-tta"), ("tiny", "pipeline"), ("tiny", "network-alone"),
                   ("tiny", "pipeline-int8"), ("tiny", "network-alone-int8")}
    # tiny.yaml's inference size for 640x480 frames (test_short_side 128) is 192x128: its INT8 pipeline is measured there too.
    own = [r for r in rows if r["input"] != "160x128"]
    assert {(r["model"], r["backend"], r["input"]) for r in own} == {("tiny", "pipeline-int8", "192x128"), ("tiny", "network-alone-int8", "192x128")}
    assert all(r["threads"] == 1 and r["latency_ms"] > 0 and r["fps"] > 0 for r in rows)
    rows = [r for r in rows if r not in own]
    tiny = [r for r in rows if r["model"] == "tiny"]
    paper = [r for r in rows if r["model"] == "paper_pose"]
    assert paper[0]["gmacs"] > tiny[0]["gmacs"] > 0 and abs(paper[0]["params"] - 12.78e6) < 0.01e6
    targets = [line for line in text.splitlines() if line.startswith("- tiny") and "no target" not in line]
    assert len(targets) == 6 and all(line.endswith(("PASS", "MISS")) for line in targets)
    assert any(line.startswith("- tiny INT8 log pipeline frames/s at its inference size 192x128: ") for line in targets)
    assert any(line.startswith("- tiny INT8 log pipeline throughput / INT8 network alone: ") for line in text.splitlines())
    assert any(line.startswith("| tiny | 160x128 |") and "| log pipeline (ORT INT8) |" in line for line in table)
    assert any("log pipeline throughput" in line for line in targets)
    assert any(line.startswith("synthetic renderer: ") and "images/s" in line for line in text.splitlines())
    # test-time augmentation (default flip): two passes, measured in the same rounds as the plain call
    by = {r["backend"]: r["latency_ms"] for r in tiny if r["input"] == "160x128"}
    tta = next(line for line in text.splitlines() if line.startswith("- tiny test-time augmentation (flip, 2 passes): "))
    assert tta.endswith(f"{by['onnx-tta'] / by['onnx']:.2f}x the plain ORT FP32 call (information, no target)")
    assert any("| ORT FP32 + test-time augmentation |" in line for line in table)


def test_gmacs_of_the_paper_posenet_match_the_paper():
    # The paper's 28.0 GFLOPs at 512x384 are 2 x MACs of the multi-scale ResNet-18 PoseNet.
    model, _ = bench._load(str(bench.BASELINE_CONFIG), None)
    assert 2 * count_gmacs(model, (384, 512)) == pytest.approx(28.0, abs=0.6)


def test_bench_arguments_are_checked():
    assert bench.parse_sizes("512x384, 320x256") == [(512, 384), (320, 256)]
    with pytest.raises(ValueError, match="WIDTHxHEIGHT"):
        bench.parse_sizes("512")
    with pytest.raises(ValueError, match="multiples of 32"):
        bench.parse_sizes("500x384")
    with pytest.raises(ValueError, match="threads"):
        bench.parse_threads("two")
    with pytest.raises(ValueError, match="exactly one --config"):
        bench.run(_args("--config", "a.yaml", "--config", "b.yaml", "--checkpoint", "x.pt"))


def test_bench_train_rows_side_by_side(tmp_path, capsys):
    out = tmp_path / "train.json"
    # tiny.yaml: 16 synthetic scenes = 4 batches, so 5 full steps also cross an epoch end.
    assert bench.run(_args("--train", "--config", "configs/tiny.yaml", "--train-steps", "5", "--json", str(out))) == 0
    rows = {r["backend"]: r for r in json.loads(out.read_text())}
    # tiny.yaml trains in FP32; where the CPU has bf16 units the fixed-batch step is timed in bf16 too.
    import torch

    from unified_net.training.trainer import bf16_is_fast

    bf16_row = {"train-network-bf16"} if bf16_is_fast(torch.device("cpu")) else set()
    assert set(rows) == {"train-full", "train-network"} | bf16_row
    for r in rows.values():
        assert r["steps"] == 5 and r["batch_size"] == 4 and r["canvas"] == "128x128"
        assert r["samples_per_s"] > 0 and 0 < r["share_of_ceiling"] == pytest.approx(r["gflops_per_s"] / 370, rel=0.02, abs=1e-4)  # both rounded
    printed = capsys.readouterr().out
    assert "whole training step vs network step alone" in printed and "train-network" in printed
    assert ("network step in bf16 autocast vs FP32" in printed) == bool(bf16_row)


def test_interleaved_medians_time_blocks_after_an_untimed_call():
    calls: list[str] = []
    fns = {k: (lambda x, k=k: calls.append(k)) for k in ("a", "b")}
    ms = bench.interleaved_medians(fns, None, runs=6, warmup=1, block=3)
    assert set(ms) == {"a", "b"} and all(v >= 0 for v in ms.values())
    # warm-up a, b; then per round and variant one untimed call and 3 timed ones, 2 rounds
    assert calls == ["a", "b"] + (["a"] * 4 + ["b"] * 4) * 2


def test_bench_profile_per_operator_type(tmp_path, capsys):
    out = tmp_path / "profile.json"
    assert bench.run(_args("--profile", "--config", "configs/tiny.yaml", "--sizes", "160x128", "--threads", "1", "--profile-calls", "2", "--json", str(out))) == 0
    profiles = json.loads(out.read_text())
    assert [p["backend"] for p in profiles] == ["torch", "onnx", "onnx"]  # torch eager, ORT FP32, ORT INT8
    assert "QLinearConv" in {r["op"] for r in profiles[2]["ops"]} and "QLinearConv" not in {r["op"] for r in profiles[1]["ops"]}
    model, cfg = bench._load("configs/tiny.yaml", None)
    gmacs = count_gmacs(inference_model(model.eval(), cfg), (128, 160))
    for p in profiles:
        assert p["calls"] == 2 and p["wall_ms"] > 0 and p["gmacs"] == pytest.approx(gmacs, abs=1e-3)
        assert sum(r["share"] for r in p["ops"]) == pytest.approx(100, abs=1)
        assert [r["ms"] for r in p["ops"]] == sorted((r["ms"] for r in p["ops"]), reverse=True)
        assert 0 < p["conv_ms"] <= p["op_ms"] and p["conv_gflops_per_s"] == pytest.approx(2 * gmacs / p["conv_ms"] * 1e3, rel=0.01)
    printed = capsys.readouterr().out
    assert printed.count("| operator | nodes per call | ms per call | share |") == 3
    with pytest.raises(ValueError, match="--train and --profile"):
        bench.run(_args("--train", "--profile"))


def test_onnx_profile_counts_the_calls_after_the_warm_up(tmp_path):
    # Every node runs once per call: with the warm-up call left out, each type's node count per
    # call is a whole number and the same for 1 and 3 profiled calls.
    model, cfg = bench._load("configs/tiny.yaml", None)
    prepared = bench.prepare_model("tiny", model, cfg, (64, 96), tmp_path, published=False, int8=False, calib=None, say=lambda *_: None)
    x = np.zeros((1, 3, 64, 96), np.float32)
    one, three = (profile.profile_onnx(prepared.fp32, x, 1, 1.0, calls) for calls in (1, 3))
    assert one.calls == 1 and three.calls == 3
    assert {r.op: r.nodes for r in one.ops} == {r.op: r.nodes for r in three.ops}
    assert all(r.nodes == int(r.nodes) >= 1 for r in three.ops)
