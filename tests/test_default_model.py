"""The shipped default model: it loads from the package, knows its names, and sees things in
the committed sample log (through the same command users run)."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

from unified_net.cli.main import main
from unified_net.model.checkpoint import DEFAULT_MODEL, load_model

pytestmark = pytest.mark.skipif(not DEFAULT_MODEL.is_file(), reason=f"no default model shipped at {DEFAULT_MODEL}")


def test_default_model_is_small_fp16_and_complete():
    assert DEFAULT_MODEL.stat().st_size <= 30 * 2**20
    model, cfg = load_model()
    assert set(cfg.tasks) == {"robot_pose", "ball_goal", "field_lines"}
    assert cfg.model.backbone == "resnet18"


def test_default_model_on_the_sample_log(repo_root, tmp_path):
    jsonl = tmp_path / "out.jsonl"
    log = repo_root / "logs" / "sample_match.mcap"
    assert main(["infer", str(log), "--jsonl", str(jsonl), "--every", "10", "--no-progress"]) == 0
    frames = [json.loads(line) for line in jsonl.read_text().splitlines()]
    assert len(frames) == 9
    # A trained model finds the field in a match recording and draws a boundary.
    assert all(f["segmentation_share"]["field"] > 0.2 for f in frames)
    assert sum(len(f.get("field_boundary", [])) > 0 for f in frames) >= 7
    assert sum(len(f["detections"]) for f in frames) > 0
    # The log carries CameraInfo and TF: robots found land near a robot of the ground truth
    # (the anchor is the feet, the ground truth the body's centre, so not exactly on it).
    from mcap.reader import make_reader

    with open(log, "rb") as f:
        truth = {t["stamp"]["sec"] * 10**9 + t["stamp"]["nanosec"]: t for t in (json.loads(m.data) for _, _, m in make_reader(f).iter_messages(topics=["/ground_truth"]))}
    assert all(f["ground_frame"] == "map" for f in frames)
    errors = [min(math.dist(d["ground"], r["world"][:2]) for r in truth[f["stamp_ns"]]["robots"])
              for f in frames for d in f["detections"] if d["class"] == "robot" and "ground" in d and truth[f["stamp_ns"]]["robots"]]
    assert len(errors) >= 3 and float(np.median(errors)) < 0.5, errors


def test_eval_without_checkpoint_reads_the_shipped_model(capsys):
    # The shipped model's config names its validation sources: asking for an unknown one
    # shows that eval opened that model (and costs no evaluation).
    assert main(["eval", "--source", "no_such_source", "--no-progress"]) == 2
    err = capsys.readouterr().err
    assert f"{DEFAULT_MODEL}: no validation source named no_such_source" in err and "hrp" in err


def test_export_without_checkpoint_exports_the_default_model(tmp_path, tiny_ckpt, monkeypatch, capsys):
    import unified_net.model.checkpoint as checkpoint
    from unified_net.export.onnx_export import read_metadata

    # The tiny checkpoint stands in for the shipped model: same code path, a smaller graph.
    monkeypatch.setattr(checkpoint, "DEFAULT_MODEL", tiny_ckpt)
    out = tmp_path / "m.onnx"
    assert main(["export", "--out", str(out)]) == 0
    assert read_metadata(out)["config"]["model"]["planes"] == 32  # configs/tiny.yaml, not the shipped model
    monkeypatch.setattr(checkpoint, "DEFAULT_MODEL", tmp_path / "not_shipped.safetensors")
    assert main(["export", "--out", str(tmp_path / "n.onnx")]) == 2
    assert "no default model shipped" in capsys.readouterr().err
