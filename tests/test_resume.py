"""Faults: SIGKILL mid-epoch then --resume == an uninterrupted run; unwritable run folder, full
disk at checkpoint time, corrupt checkpoints; non-finite losses and gradients (stop / skip)."""

from __future__ import annotations

import errno
import io
import json
import os
import signal
import subprocess
import sys
import time

import pytest
import torch
import yaml
from toy_data import make_toy_samples

from unified_net.core.config import load_config, validate_tree
from unified_net.core.outputs import stale_temps
from unified_net.model.checkpoint import CheckpointError, read_checkpoint
from unified_net.training.trainer import Trainer, TrainingError

# Real rendered scenes (synthetic source) through the real CLI; 8 scenes, batch 2: 4 steps an epoch.
CLI_CONFIG = {
    "model": {"planes": 16, "input": {"height": 64, "width": 64, "test_short_side": 64}},
    "tasks": {"robot_pose": {"s2_planes": 8}, "ball_goal": {"weight": 10.0}, "field_lines": {}},
    "data": {"train": [{"kind": "synthetic", "path": "generate", "options": {"count": 8, "seed": 0, "width": 128, "height": 96}}]},
    "train": {"epochs": 2, "batch_size": 2, "lr": 1e-3, "threads": 1, "seed": 3, "deterministic": True, "checkpoint_every_steps": 1},
}


def metric_steps(run) -> list[int]:
    path = run / "metrics.jsonl"
    if not path.is_file():
        return []
    steps = []
    for line in path.read_text().splitlines():
        try:
            steps.append(json.loads(line)["step"])
        except (json.JSONDecodeError, KeyError):
            pass  # a line being written
    return steps


def test_sigkill_mid_epoch_then_resume_matches_an_uninterrupted_run(tmp_path, repo_root):
    cfg_path = tmp_path / "run.yaml"
    cfg_path.write_text(yaml.safe_dump(CLI_CONFIG))
    run = tmp_path / "run"
    cli = [sys.executable, "-m", "unified_net", "train", "--config", str(cfg_path), "--out", str(run), "--no-progress"]
    proc = subprocess.Popen(cli, cwd=repo_root, stdout=subprocess.PIPE, stderr=subprocess.STDOUT)
    deadline = time.time() + 60
    while max(metric_steps(run), default=0) < 2:  # step 2 logged: steps 1..2 of 4 are done
        assert proc.poll() is None, proc.stdout.read().decode()
        assert time.time() < deadline, "the training subprocess made no progress"
        time.sleep(0.02)
    proc.send_signal(signal.SIGKILL)
    proc.wait()
    assert proc.returncode == -signal.SIGKILL
    killed_at = read_checkpoint(run / "last.pt")
    assert killed_at["epoch"] == 0 and 0 < killed_at["position"] < 8, (killed_at["epoch"], killed_at["position"])  # mid-epoch

    resumed = subprocess.run(cli + ["--resume"], cwd=repo_root, capture_output=True, text=True, timeout=120)
    assert resumed.returncode == 0, resumed.stdout + resumed.stderr
    assert f"resumed from {run / 'last.pt'}: epoch 0, step {killed_at['step']}" in resumed.stdout
    final = read_checkpoint(run / "last.pt")
    assert (final["epoch"], final["step"]) == (2, 8)
    assert metric_steps(run) == list(range(1, 9))  # rows after the resumed checkpoint were replaced
    assert not stale_temps(run)

    # The same config and seed without interruption (and without per-step checkpoints, which
    # must not change training), in this process.
    reference = Trainer(load_config(cfg_path, ["train.checkpoint_every_steps=0"]), tmp_path / "reference", progress=False, log=lambda *a: None)
    reference.run()
    expected = reference.model.state_dict()
    worst = max(((final["model"][k] - v).abs().max().item(), k) for k, v in expected.items() if v.is_floating_point())
    assert worst[0] <= 1e-6, worst


TINY = {
    "model": {"planes": 16, "input": {"height": 64, "width": 64, "test_short_side": 64}},
    "tasks": {"robot_pose": {"s2_planes": 8}, "ball_goal": {}, "field_lines": {}},
    "data": {"augment": {"enabled": False}},
    "train": {"batch_size": 2, "lr": 1e-3, "epochs": 100, "threads": 1, "seed": 0},
}


def tiny(tmp_path, samples=4, **train) -> Trainer:
    tree = yaml.safe_load(yaml.safe_dump(TINY))
    tree["train"].update(train)
    return Trainer(validate_tree(tree), tmp_path, train_sources=[make_toy_samples(samples)], progress=False, log=lambda *a: None)


def test_run_folder_that_cannot_be_written_is_a_clear_error(tmp_path):
    (tmp_path / "a_file").write_text("in the way")
    trainer = tiny(tmp_path / "a_file" / "run", max_steps=1)
    with pytest.raises(TrainingError, match=r"cannot write to the run folder .*a_file/run"):
        trainer.run()
    assert trainer.step == 0  # refused before any training


def test_full_disk_at_checkpoint_time_keeps_the_previous_checkpoint(tmp_path, monkeypatch):
    trainer = tiny(tmp_path, max_steps=4, checkpoint_every_steps=1)
    real_save = torch.save

    def disk_fills_up(obj, f, *args, **kwargs):  # from step 3 on, the disk is full halfway through the write
        if trainer.step < 3:
            return real_save(obj, f, *args, **kwargs)
        buffer = io.BytesIO()
        real_save(obj, buffer)
        f.write(buffer.getvalue()[: buffer.tell() // 2])
        raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC))

    monkeypatch.setattr(torch, "save", disk_fills_up)
    with pytest.raises(TrainingError, match=r"cannot write checkpoint at step 3: .*last\.pt: no space left on device \(.* free in .*\); the previous file is untouched"):
        trainer.run()
    monkeypatch.undo()
    good = read_checkpoint(tmp_path / "last.pt")
    assert good["step"] == 2
    assert not stale_temps(tmp_path)  # the half-written temporary is gone


@pytest.fixture(scope="module")
def one_step_checkpoint(tmp_path_factory):
    out = tmp_path_factory.mktemp("one_step")
    tiny(out, max_steps=1).run()
    return out / "last.pt"


def test_corrupt_checkpoint_at_resume_names_the_file(tmp_path, one_step_checkpoint):
    data = one_step_checkpoint.read_bytes()
    cut = tmp_path / "cut.pt"
    cut.write_bytes(data[: len(data) // 2])  # e.g. copied while being written elsewhere
    with pytest.raises(CheckpointError, match=r"cut\.pt: corrupt"):
        tiny(tmp_path / "run", max_steps=2).run(resume=cut)
    with pytest.raises(CheckpointError, match=r"missing\.pt: checkpoint not found"):
        tiny(tmp_path / "run", max_steps=2).run(resume=tmp_path / "missing.pt")


def test_resume_refuses_weights_only_and_other_data(tmp_path, one_step_checkpoint):
    ckpt = torch.load(one_step_checkpoint, weights_only=True)
    weights_only = {k: ckpt[k] for k in ("format", "config", "metadata", "model")}
    torch.save(weights_only, tmp_path / "weights.pt")
    with pytest.raises(CheckpointError, match=r"weights\.pt: holds no training state"):
        tiny(tmp_path / "run", max_steps=2).run(resume=tmp_path / "weights.pt")
    with pytest.raises(CheckpointError, match=r"last\.pt: does not fit this config: .*sizes"):
        tiny(tmp_path / "run", samples=6, max_steps=2).run(resume=one_step_checkpoint)  # the data changed


def poison_loss(trainer: Trainer, task: str, at_step: int, batches: int) -> None:
    """`batches` batches in a row from step `at_step` on get an infinite loss for `task`."""
    real_loss = trainer.tasks[task].loss
    poisoned_batches = []

    def poisoned(outputs, targets):
        terms = real_loss(outputs, targets)
        if trainer.step >= at_step and len(poisoned_batches) < batches:
            poisoned_batches.append(trainer.step)
            first = next(iter(terms))
            terms[first] = terms[first] * float("inf")
        return terms

    trainer.tasks[task].loss = poisoned


def test_nan_policy_skip_drops_the_batch_and_goes_on(tmp_path):
    warnings = []
    trainer = tiny(tmp_path, max_steps=3, nan_policy="skip")
    trainer.log = warnings.append
    poison_loss(trainer, "ball_goal", at_step=1, batches=1)
    summary = trainer.run()
    assert summary["steps"] == 3
    assert any("non-finite loss of task ball_goal at step 1" in w and "skipped" in w for w in warnings), warnings
    assert metric_steps(tmp_path) == [1, 2, 3]
    assert all(torch.isfinite(p).all() for p in trainer.model.parameters())


def test_non_finite_gradients_stop_naming_the_step_and_the_head(tmp_path):
    trainer = tiny(tmp_path, max_steps=3)
    weight = trainer.model.heads["field_lines"].logits[2].weight
    weight.register_hook(lambda g: g * float("nan") if trainer.step == 1 else g)  # finite loss, bad gradient
    with pytest.raises(TrainingError, match=r"non-finite gradients in head of task field_lines \(the loss was finite\) at step 1 .*stopped"):
        trainer.run()
    assert trainer.step == 1


def test_nan_policy_skip_stops_when_a_whole_epoch_is_non_finite(tmp_path):
    trainer = tiny(tmp_path, max_steps=5, nan_policy="skip")
    poison_loss(trainer, "robot_pose", at_step=1, batches=1000)
    with pytest.raises(TrainingError, match=r"every batch of epoch 1 .*non-finite"):
        trainer.run()
    assert trainer.step == 1 and read_checkpoint(tmp_path / "last.pt")["step"] == 1


def test_ema_is_validated_kept_in_best_and_resumed_exactly(tmp_path):
    """With train.ema_decay, best.pt holds the moving average (not the raw weights of last.pt),
    which equals the average recomputed from the raw weights after each step; a run stopped and
    resumed ends with the same average as an uninterrupted one."""
    full = tiny(tmp_path / "full", ema_decay=0.9, max_steps=4, deterministic=True)
    raw_after_each_step = []
    full.model.register_forward_pre_hook(lambda m, i: raw_after_each_step.append({k: v.detach().clone() for k, v in m.state_dict().items()}) if m.training else None)
    full.run()
    best, last = read_checkpoint(tmp_path / "full" / "best.pt"), read_checkpoint(tmp_path / "full" / "last.pt")
    name = next(k for k, v in last["model"].items() if v.is_floating_point() and v.ndim == 4)
    assert not torch.allclose(best["model"][name], last["model"][name])
    # The average by hand: the step-k weights are what the forward of step k+1 saw (the last from last.pt).
    states = raw_after_each_step[1:] + [last["model"]]
    expected = states[0][name].clone()
    for n, state in enumerate(states[1:], start=1):
        d = min(0.9, (1 + n) / (10 + n))
        expected = d * expected + (1 - d) * state[name]
    assert torch.allclose(best["model"][name], expected, atol=1e-6)

    part = tiny(tmp_path / "part", ema_decay=0.9, max_steps=2, deterministic=True)
    part.run()
    resumed = tiny(tmp_path / "part", ema_decay=0.9, max_steps=4, deterministic=True)
    resumed.run(resume=tmp_path / "part" / "last.pt")
    again = read_checkpoint(tmp_path / "part" / "best.pt")["model"]
    assert max((again[k] - v).abs().max().item() for k, v in best["model"].items() if v.is_floating_point()) <= 1e-6
    no_ema = read_checkpoint(tmp_path / "full" / "last.pt")
    del no_ema["ema"]
    torch.save(no_ema, tmp_path / "no_ema.pt")
    with pytest.raises(CheckpointError, match="no moving average"):
        tiny(tmp_path / "other", ema_decay=0.9).resume(tmp_path / "no_ema.pt")
