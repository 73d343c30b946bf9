"""One progress convention for the long steps (issue 34 item 2): with stderr redirected to a
file, the real CLI writes plain "NAME: done/total (pct) unit" lines (core.progress), never `\\r`
bars; infer counts towards the log's frame total (the committed MCAP log states its message
counts), eval towards its images, and training's validation reports its loss and metric passes."""

from __future__ import annotations

import os
import re
import subprocess
import sys
from pathlib import Path

from toy_data import make_toy_samples

from unified_net.core.config import validate_tree
from unified_net.io.image_sources import ImageSource
from unified_net.training.trainer import Trainer


def _redirected(args: list[str], repo_root: Path, tmp_path: Path) -> str:
    """The CLI in a subprocess with stderr into a file (not a terminal) -> what it wrote there."""
    err = tmp_path / "stderr.log"
    env = {**os.environ, "PYTHONPATH": str(repo_root), "OMP_NUM_THREADS": "1"}
    with open(err, "w") as f:
        done = subprocess.run([sys.executable, "-m", "unified_net", *args], cwd=repo_root, env=env, stdout=subprocess.DEVNULL, stderr=f, timeout=600)
    text = err.read_text()
    assert done.returncode == 0, text
    assert "\r" not in text
    return text


def test_infer_redirected_prints_plain_lines_towards_the_logs_frame_total(repo_root, tiny_ckpt, tmp_path):
    log = repo_root / "logs" / "sample_match.mcap"
    assert ImageSource(log).frame_total() == 90 and ImageSource(log, every=4).frame_total() == 23  # 0, 4, ..., 88
    assert ImageSource(log, end_s=2.0).frame_total() is None  # a window: not known before reading
    text = _redirected(["infer", str(log), "--model", str(tiny_ckpt), "--every", "10", "--jsonl", str(tmp_path / "out.jsonl")], repo_root, tmp_path)
    assert re.search(r"^infer: 9/9 \(100 %\) frame, .*ETA 0:00:00", text, re.M), text


def test_eval_redirected_prints_plain_lines(repo_root, tiny_ckpt, tmp_path):
    text = _redirected(["eval", "--checkpoint", str(tiny_ckpt), "--data", "synthetic:generate", "--limit", "3"], repo_root, tmp_path)
    assert re.search(r"^eval: 3/3 \(100 %\) img, ", text, re.M), text


def test_validation_inside_training_reports_its_loss_and_metric_passes(capsys, tmp_path):
    tree = {
        "model": {"planes": 16, "input": {"height": 64, "width": 64, "test_short_side": 64}},
        "tasks": {"robot_pose": {"s2_planes": 8}, "ball_goal": {}, "field_lines": {}},
        "data": {"augment": {"enabled": False}},
        "train": {"epochs": 1, "batch_size": 2, "threads": 1, "max_steps": 2},
    }
    trainer = Trainer(validate_tree(tree), tmp_path, train_sources=[make_toy_samples(4)], val_sources=[make_toy_samples(3, seed=5)], progress=True, log=lambda *a: None)
    trainer.run()
    err = capsys.readouterr().err
    assert "\r" not in err
    assert re.search(r"^validation losses: 2/2 \(100 %\) batch", err, re.M), err  # 3 samples in batches of 2
    assert re.search(r"^validation metrics: 3/3 \(100 %\) img", err, re.M), err


def test_tune_reports_its_network_pass(tiny_ckpt, tmp_path, capsys):
    from unified_net.cli.main import main

    data = tmp_path / "synth"
    assert main(["synth", "--out", str(data), "--count", "3", "--width", "160", "--height", "120", "--no-progress"]) == 0
    capsys.readouterr()
    assert main(["tune", "--checkpoint", str(tiny_ckpt), "--data", f"synthetic:{data}", "--out", str(tmp_path / "tuned.pt")]) == 0
    err = capsys.readouterr().err
    assert "\r" not in err
    assert re.search(r"^tune: network pass: 3/3 \(100 %\) img", err, re.M), err
    # then each task's sweep, counted (its length is the task's own)
    assert re.search(r"^tune: ball_goal sweep: [1-9]\d* decoding", err, re.M) and re.search(r"^tune: robot_pose sweep: [1-9]\d* decoding", err, re.M), err
