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


def test_demo_says_when_it_replaces_its_earlier_outputs(tmp_path, monkeypatch, capsys):
    """make demo's second run names the outputs of the first before it replaces them."""
    from unified_net.cli import demo
    from unified_net.synth.match import render_match

    log = tmp_path / "short.mcap"
    render_match(log, seconds=0.5, fps=4, seed=1, width=160, height=120, include_masks=False, progress=False)
    monkeypatch.setattr(demo, "SAMPLE_LOG", log)
    monkeypatch.setattr(demo, "OUT_DIR", tmp_path / "demo")
    assert demo.main() == 0
    assert "replacing" not in capsys.readouterr().out
    assert demo.main() == 0
    out = capsys.readouterr().out
    assert "replacing the earlier demo outputs" in out and "sample_match.rrd" in out and "sample_match.jsonl" in out


def test_the_shipped_config_states_the_inference_size_export_uses(repo_root):
    """configs/unified.yaml's comment and the model card name the image size and the network
    input size that export and bench use for a 640x480 camera (the sides rounded up to 64)."""
    from unified_net.core.config import load_config
    from unified_net.export.onnx_export import default_input_size

    cfg = load_config(repo_root / "configs" / "unified.yaml")
    h, w = default_input_size(cfg)
    short = cfg.model.input.test_short_side
    image = f"{round(640 * short / 480)}x{short}"
    line = next(line for line in (repo_root / "configs" / "unified.yaml").read_text().splitlines() if "test_short_side" in line and line.strip().startswith("input"))
    assert f"{image} image in a {w}x{h} network input" in line
    assert f"a {image} image, letterboxed into the\n  {w}x{h} network input" in (repo_root / "README.md").read_text()
