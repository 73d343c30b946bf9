"""Paths in a config resolve against the config file's folder, not the working directory
(issue 34 item 1): the shipped configs from another folder, a team's config in a folder of its
own trained by the real CLI from a third folder, the resolved config of the run folder resumed
from a fourth, and what a missing path says (the config file, the key, the path as written and
where it resolved to)."""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
from pathlib import Path

import yaml

from unified_net.cli.main import main
from unified_net.core.config import load_config
from unified_net.model.checkpoint import read_checkpoint

TINY = {
    "model": {"planes": 16, "input": {"height": 64, "width": 64, "test_short_side": 64}},
    "tasks": {"robot_pose": {"s2_planes": 8}, "ball_goal": {}, "field_lines": {}},
    "data": {"augment": {"enabled": False}},
    "train": {"epochs": 1, "batch_size": 2, "threads": 1, "seed": 0, "max_steps": 1},
}


def _cli(args: list[str], cwd: Path, repo_root: Path) -> subprocess.CompletedProcess:
    env = {**os.environ, "PYTHONPATH": str(repo_root), "OMP_NUM_THREADS": "1"}
    return subprocess.run([sys.executable, "-m", "unified_net", *args], cwd=cwd, env=env, capture_output=True, text=True, timeout=600)


def test_every_shipped_config_names_existing_paths_from_another_folder(repo_root, shared_data, tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)  # nothing of the checkout is reachable relative to here
    checked = 0
    for path in sorted((repo_root / "configs").glob("*.yaml")):
        cfg = load_config(path)
        for src in cfg.data.train + cfg.data.val:
            for field in src.path_fields():
                value = getattr(src, field)
                assert Path(value).is_absolute() and Path(value).exists(), (path.name, src.name, field, value)
                checked += 1
        if cfg.train.init:
            assert Path(cfg.train.init).is_file(), (path.name, cfg.train.init)
            checked += 1
    assert checked > 30


def test_relative_paths_follow_the_config_and_set_paths_the_working_directory(tmp_path, monkeypatch):
    team = tmp_path / "team"
    team.mkdir()
    config = team / "cfg.yaml"
    tree = {
        **TINY,
        "data": {"train": [{"kind": "voc", "path": "../data/voc", "images": "/abs/images"}, {"kind": "synthetic", "path": "generate"}], "val": [{"kind": "synthetic", "path": "synth_out"}]},
        "train": {"init": "weights/start.pt"},
        "model": {"pretrained": "../backbone.pt"},
    }
    config.write_text(yaml.safe_dump(tree))
    elsewhere = tmp_path / "elsewhere"
    elsewhere.mkdir()
    monkeypatch.chdir(elsewhere)
    cfg = load_config(Path("..") / "team" / "cfg.yaml")
    assert cfg.data.train[0].path == str(tmp_path / "data" / "voc")  # `..` folded, as written
    assert cfg.data.train[0].images == "/abs/images"  # absolute: kept
    assert cfg.data.train[1].path == "generate"  # the renderer, not a path
    assert cfg.data.val[0].path == str(team / "synth_out")
    assert cfg.train.init == str(team / "weights" / "start.pt")
    assert cfg.model.pretrained == str(tmp_path / "backbone.pt")
    cfg = load_config(config, ["train.init=runs/x/best.pt", "data.train.0.path=/data/voc"])
    assert cfg.train.init == str(elsewhere / "runs" / "x" / "best.pt")  # typed in the shell: the working directory
    assert cfg.data.train[0].path == "/data/voc"


def test_a_shipped_model_stores_its_paths_relative_to_where_it_was_written(tmp_path, monkeypatch):
    """A run's config holds absolute paths (for --resume); the .safetensors made from it holds
    them relative to the working directory, so that it names no machine's folders and resolves
    to the same files from a clone's root; a .pt copy keeps them absolute."""
    import torch

    from unified_net.model.checkpoint import config_of, save_checkpoint, save_with_task_options

    team = tmp_path / "checkout"
    (team / "configs").mkdir(parents=True)
    config = team / "configs" / "cfg.yaml"
    tree = {**TINY, "data": {"train": [{"kind": "voc", "path": "../../data/voc"}, {"kind": "synthetic", "path": "generate"}]},
            "train": {**TINY["train"], "init": "../weights/start.safetensors"}}
    config.write_text(yaml.safe_dump(tree))
    cfg = load_config(config)
    assert os.path.isabs(cfg.train.init) and os.path.isabs(cfg.data.train[0].path)
    run = tmp_path / "run.pt"
    save_checkpoint(run, torch.nn.Linear(2, 2), cfg)
    monkeypatch.chdir(team)
    shipped = config_of(read_checkpoint(save_with_task_options(run, team / "model.safetensors", {})))
    assert shipped.train.init == os.path.join("weights", "start.safetensors")
    assert shipped.data.train[0].path == os.path.join("..", "data", "voc") and shipped.data.train[1].path == "generate"
    assert os.path.abspath(shipped.data.train[0].path) == cfg.data.train[0].path  # the same file from here
    kept = config_of(read_checkpoint(save_with_task_options(run, tmp_path / "copy.pt", {})))
    assert kept.train.init == cfg.train.init


def test_a_config_in_its_own_folder_trains_from_a_third_folder_and_its_run_resumes_from_a_fourth(repo_root, shared_data, tmp_path):
    """The real CLI in subprocesses: torso21 labels beside the config (path) and the frames in
    the shared data (images), both relative to the config's folder."""
    team = tmp_path / "team"
    (team / "labels").mkdir(parents=True)
    shutil.copy(repo_root / "configs" / "labels" / "frames_boxes.yaml", team / "labels" / "frames.yaml")
    frames = os.path.relpath(shared_data / "frames", team)
    config = team / "cfg.yaml"
    config.write_text(yaml.safe_dump({**TINY, "data": {**TINY["data"], "train": [{"kind": "torso21", "path": "labels/frames.yaml", "images": frames, "limit": 4}]}}))
    work = tmp_path / "work"
    work.mkdir()
    done = _cli(["train", "--config", "../team/cfg.yaml", "--out", "run", "--no-progress"], work, repo_root)
    assert done.returncode == 0, done.stderr
    run = work / "run"
    saved = yaml.safe_load((run / "config.yaml").read_text())["data"]["train"][0]
    assert saved["path"] == str(team / "labels" / "frames.yaml") and saved["images"] == str(shared_data / "frames")
    assert read_checkpoint(run / "last.pt")["config"]["data"]["train"][0]["images"] == str(shared_data / "frames")
    other = tmp_path / "other"
    other.mkdir()
    resumed = _cli(["train", "--config", str(run / "config.yaml"), "--resume", str(run / "last.pt"), "--set", "train.max_steps=2", "--no-progress"], other, repo_root)
    assert resumed.returncode == 0, resumed.stderr
    assert read_checkpoint(run / "last.pt")["step"] == 2


def test_a_missing_path_names_the_config_the_key_the_path_as_written_and_resolved(tmp_path, monkeypatch, capsys):
    team = tmp_path / "team"
    team.mkdir()
    config = team / "cfg.yaml"
    config.write_text(
        yaml.safe_dump({**TINY, "data": {"train": [{"kind": "synthetic", "path": "generate", "options": {"count": 2}}], "val": [{"kind": "coco_keypoints", "path": "../nowhere/ann.json"}]}})
    )
    monkeypatch.chdir(tmp_path)
    assert main(["train", "--config", "team/cfg.yaml", "--out", str(tmp_path / "run")]) == 2
    err = capsys.readouterr().err.strip()
    assert err == (f"error: team/cfg.yaml: data.val.0.path: coco_keypoints data ../nowhere/ann.json not found (resolved against the config's folder: {tmp_path / 'nowhere' / 'ann.json'})"), err
    assert main(["train", "--config", "team/cfg.yaml", "--out", str(tmp_path / "run"), "--set", "data.val=[]", "--set", "train.init=start.pt"]) == 2
    err = capsys.readouterr().err.strip()
    assert err == f"error: --set: train.init: weights to start from start.pt not found (resolved against the working directory: {tmp_path / 'start.pt'})", err
    config.write_text(yaml.safe_dump({**TINY, "data": {"train": [{"kind": "images", "path": ".", "images": "frames"}]}}))
    assert main(["train", "--config", str(config), "--out", str(tmp_path / "run")]) == 2
    err = capsys.readouterr().err.strip()
    assert err == f"error: {config}: data.train.0.images: image folder frames not found (resolved against the config's folder: {team / 'frames'})", err
