"""The `unified-net` command end to end: help texts, a real training run, clear errors."""

from __future__ import annotations

import subprocess
import sys

import pytest

from unified_net.cli.main import SUBCOMMANDS, build_parser, main


@pytest.mark.parametrize("command", sorted(SUBCOMMANDS))
def test_every_subcommand_documents_its_flags(command):
    parser = build_parser()
    sub = parser._subparsers._group_actions[0].choices[command]
    flags = [a for a in sub._actions if a.option_strings and a.dest != "help"]
    assert flags, f"{command} has no flags"
    undocumented = [a.option_strings[0] for a in flags if not a.help]
    assert not undocumented, f"{command}: flags without help: {undocumented}"


def test_console_help_runs():
    out = subprocess.run([sys.executable, "-m", "unified_net", "--help"], capture_output=True, text=True, check=True).stdout
    for command in SUBCOMMANDS:
        assert command in out
    infer_row = " ".join(out.split()).split(" infer ")[1]
    assert infer_row.startswith("run the network on a log (MCAP, rosbag2 folder, .db3 bag), image folder or video")


def test_train_command_writes_checkpoints_and_resolved_config(tmp_path, repo_root, capsys):
    out = tmp_path / "run"
    rc = main(["train", "--config", str(repo_root / "configs" / "tiny.yaml"), "--out", str(out), "--no-progress",
               "--set", "train.max_steps=2", "--set", "data.train.0.options.count=8"])
    assert rc == 0
    assert (out / "last.pt").is_file() and (out / "metrics.jsonl").is_file()
    resolved = (out / "config.yaml").read_text()
    assert "max_steps: 2" in resolved and "limb_encoding: heatmap" in resolved


def test_missing_data_path_is_one_clear_message(tmp_path, capsys):
    cfg = tmp_path / "cfg.yaml"
    cfg.write_text("tasks: {robot_pose: {}}\ndata:\n  train:\n    - {kind: coco_keypoints, path: /nowhere/ann.json}\n")
    assert main(["train", "--config", str(cfg), "--out", str(tmp_path / "run")]) == 2
    err = capsys.readouterr().err
    assert "/nowhere/ann.json" in err and "Traceback" not in err


def test_unknown_task_in_config_is_one_clear_message(tmp_path, capsys):
    cfg = tmp_path / "cfg.yaml"
    cfg.write_text("tasks: {ball_detector: {}}\n")
    assert main(["train", "--config", str(cfg)]) == 2
    err = capsys.readouterr().err
    assert "cfg.yaml" in err and "unknown task 'ball_detector'" in err
