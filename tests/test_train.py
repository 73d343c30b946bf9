"""Training: config validation, overfitting a handful of scenes, NaN handling, checkpoints."""

from __future__ import annotations

import pytest
import torch
import yaml
from toy_data import make_toy_samples

from unified_net.core.config import ConfigError, load_config, validate_tree
from unified_net.data.dataset import collate
from unified_net.model.checkpoint import CheckpointError, load_model, read_checkpoint
from unified_net.training.trainer import Trainer, TrainingError, bf16_is_fast, compute_losses

TINY = {
    "model": {"planes": 32, "input": {"height": 128, "width": 128, "test_short_side": 128}},
    "tasks": {"robot_pose": {"s2_planes": 16}, "ball_goal": {"weight": 10.0}, "field_lines": {}},
    "data": {"augment": {"enabled": False}},
    "train": {"batch_size": 4, "lr": 2e-3, "epochs": 1000, "threads": 2, "seed": 0},
}


def tiny_cfg(**train):
    tree = yaml.safe_load(yaml.safe_dump(TINY))
    tree["train"].update(train)
    return validate_tree(tree)


def test_unknown_key_is_an_error_naming_key_and_file(tmp_path):
    path = tmp_path / "bad.yaml"
    path.write_text("model: {backbone: resnet18, plains: 64}\ntasks: {robot_pose: {}}\n")
    with pytest.raises(ConfigError) as err:
        load_config(path)
    assert "bad.yaml" in str(err.value) and "model.plains" in str(err.value)
    path.write_text("tasks: {robot_pose: {sigmaa: 2}}\n")
    with pytest.raises(ConfigError, match="sigmaa"):
        load_config(path)
    path.write_text("tasks: {ball_detection: {}}\n")
    with pytest.raises(ConfigError, match="unknown task 'ball_detection'"):
        load_config(path)


def test_set_overrides_and_resolved_defaults(repo_root):
    cfg = load_config(repo_root / "configs" / "tiny.yaml", ["train.lr=0.5", "tasks.ball_goal.threshold=0.4"])
    assert cfg.train.lr == 0.5
    assert cfg.tasks["ball_goal"]["threshold"] == 0.4
    assert cfg.tasks["robot_pose"]["limb_encoding"] == "heatmap"  # defaults are filled in
    with pytest.raises(ConfigError, match="KEY=VALUE"):
        load_config(repo_root / "configs" / "tiny.yaml", ["train.lr"])


def eval_losses(trainer, batch):
    trainer.model.eval()
    with torch.no_grad():
        _, logged, _ = compute_losses(trainer.model(batch[0]), batch[1], trainer.tasks)
    trainer.model.train()
    return logged


def test_overfitting_a_handful_of_scenes_halves_every_task_loss(tmp_path):
    overfit_halves_every_task_loss(tiny_cfg(max_steps=70), tmp_path)
    rows = [line for line in (tmp_path / "metrics.jsonl").read_text().splitlines() if line]
    assert len(rows) >= 70 and "robot_pose.limbs" in rows[0]


def overfit_halves_every_task_loss(cfg, tmp_path) -> None:
    """Train `cfg` on 4 toy scenes; every task's loss on them must at least halve."""
    samples = make_toy_samples(4, seed=3)
    # The same 4 scenes 20 times per epoch: few epoch-end checkpoints, many steps.
    trainer = Trainer(cfg, tmp_path, train_sources=[samples * 20], progress=False, log=lambda *a: None)
    batch = collate([trainer.train_set[i] for i in range(4)])
    before = eval_losses(trainer, batch)
    trainer.run()
    after = eval_losses(trainer, batch)
    for task in ("robot_pose", "ball_goal", "field_lines"):
        assert after[task] < 0.5 * before[task], (task, before[task], after[task])
    assert (tmp_path / "last.pt").is_file() and (tmp_path / "config.yaml").is_file()


def test_checkpoint_carries_config_and_names(tmp_path):
    cfg = tiny_cfg(max_steps=2)
    trainer = Trainer(cfg, tmp_path, train_sources=[make_toy_samples(4)], progress=False, log=lambda *a: None)
    trainer.run()
    ckpt = read_checkpoint(tmp_path / "last.pt")
    assert ckpt["metadata"]["robot_pose"]["keypoints"][0] == "head"
    assert ckpt["metadata"]["ball_goal"]["classes"] == ["ball", "goalpost", "robot"]
    model, loaded_cfg = load_model(tmp_path / "last.pt")
    x = torch.randn(1, 3, 128, 128)
    trainer.model.eval()
    with torch.no_grad():
        a, b = trainer.model(x), model(x)
    assert all(torch.allclose(a[k], b[k], atol=1e-6) for k in a)
    assert loaded_cfg.model.planes == 32


def test_bf16_auto_follows_the_cpu_and_trains(tmp_path):
    logs: list[str] = []
    trainer = Trainer(tiny_cfg(max_steps=2, bf16="auto"), tmp_path, train_sources=[make_toy_samples(4)], progress=False, log=logs.append)
    fast = bf16_is_fast(torch.device("cpu"))
    assert trainer.bf16 is fast and f"train.bf16 auto: bfloat16 autocast {'on' if fast else 'off'}" in "\n".join(logs)
    seen = []
    trainer.model.register_forward_hook(lambda m, i, out: seen.append({v.dtype for v in out.values()}))
    trainer.run()
    assert seen and seen[0] == ({torch.bfloat16} if fast else {torch.float32})  # the heads' maps under autocast
    assert Trainer(tiny_cfg(bf16=True), tmp_path / "on", train_sources=[make_toy_samples(4)], progress=False, log=logs.append).bf16 is True
    with pytest.raises(ConfigError, match="train.bf16"):
        tiny_cfg(bf16="fast")


def test_checkpoint_of_another_architecture_is_refused(tmp_path):
    cfg = tiny_cfg(max_steps=1)
    Trainer(cfg, tmp_path, train_sources=[make_toy_samples(4)], progress=False, log=lambda *a: None).run()
    ckpt = read_checkpoint(tmp_path / "last.pt")
    ckpt["config"]["model"]["planes"] = 64  # the weights no longer fit the architecture
    torch.save(ckpt, tmp_path / "other.pt")
    with pytest.raises(CheckpointError, match="do not match"):
        load_model(tmp_path / "other.pt")
    (tmp_path / "junk.pt").write_bytes(b"\x00garbage")
    with pytest.raises(CheckpointError, match="junk.pt"):
        load_model(tmp_path / "junk.pt")


def test_nan_loss_stops_naming_step_and_keeps_last_good_checkpoint(tmp_path):
    cfg = tiny_cfg(max_steps=6, checkpoint_every_steps=1)
    samples = make_toy_samples(4)
    trainer = Trainer(cfg, tmp_path, train_sources=[samples], progress=False, log=lambda *a: None)
    task = trainer.tasks["field_lines"]
    real_loss = task.loss

    def poisoned(outputs, targets):  # a fault injected from step 3 on
        terms = real_loss(outputs, targets)
        if trainer.step >= 3:
            terms["ce"] = terms["ce"] * float("nan")
        return terms

    task.loss = poisoned
    with pytest.raises(TrainingError, match=r"field_lines at step 3"):
        trainer.run()
    good = read_checkpoint(tmp_path / "last.pt")
    assert good["step"] == 3
    assert all(torch.isfinite(v).all() for v in good["model"].values() if v.is_floating_point())


def test_validation_reports_task_metrics_and_keeps_the_best_by_ap(tmp_path):
    cfg = tiny_cfg(max_steps=2, best_metric="robot_pose.AP")
    logs: list[str] = []
    trainer = Trainer(cfg, tmp_path, train_sources=[make_toy_samples(4)], val_sources=[make_toy_samples(3, seed=9)], progress=False, log=logs.append)
    trainer.run()
    import json

    # The console: the best_metric first, then each task's metrics (not only the losses).
    first = next(line for line in logs if line.startswith("validation at step 1: robot_pose.AP = "))
    assert "(best so far: best.pt)" in first
    report = logs[logs.index(next(line for line in logs if line.startswith("validation at step 2: robot_pose.AP = "))):]
    rows = [json.loads(line) for line in (tmp_path / "metrics.jsonl").read_text().splitlines() if line]
    aps = {r["step"]: r["val.robot_pose.AP"] for r in rows if "val.robot_pose.AP" in r}
    best_step = max(aps, key=lambda step: (aps[step], -step))  # the first of equals stays the best
    assert ("(best so far: best.pt)" if best_step == 2 else "(best: ") in report[0]
    assert any(line.startswith("  robot_pose: loss ") and " AP " in line and " AP50 " in line for line in report)
    assert any(line.startswith("  ball_goal: ") and " F1 " in line for line in report)
    assert any(line.startswith("  field_lines: ") and " mIoU " in line for line in report)
    # best.pt: weights, config and step, without the optimiser state that only --resume needs
    best, last = read_checkpoint(tmp_path / "best.pt"), read_checkpoint(tmp_path / "last.pt")
    assert "optimizer" not in best and "optimizer" in last and best["step"] == best_step  # the validation of the highest AP
    assert (tmp_path / "best.pt").stat().st_size < 0.6 * (tmp_path / "last.pt").stat().st_size

    rows = [json.loads(line) for line in (tmp_path / "metrics.jsonl").read_text().splitlines() if line]
    val = [r for r in rows if "val.loss" in r]
    assert val, "no validation row"
    for key in ("val.robot_pose.AP", "val.ball_goal.F1", "val.field_lines.IoU.lines", "val.robot_pose.limbs"):
        assert any(k.startswith(key) for k in val[-1]), (key, sorted(val[-1]))
    assert 0.0 <= val[-1]["val.robot_pose.AP"] <= 1.0
    assert (tmp_path / "best.pt").is_file()
    assert read_checkpoint(tmp_path / "best.pt")["best"] == pytest.approx(val[-1]["val.robot_pose.AP"])


def test_repeats_of_an_oversampled_sample_get_fresh_augmentations(tmp_path):
    tree = yaml.safe_load(yaml.safe_dump(TINY))
    tree["data"]["augment"] = {"enabled": True}
    cfg = validate_tree(tree)
    one, seven = make_toy_samples(1, seed=3), make_toy_samples(7, seed=4)
    # Equal weights over 1 + 7 samples: the single sample is drawn 4 times per epoch.
    trainer = Trainer(cfg, tmp_path, train_sources=[one, seven], progress=False, log=lambda *a: None)
    loader, _, _ = trainer.batches()
    keys = [key for chunk in loader.batch_sampler for key in chunk if key[0] == 0]
    assert len(keys) == 4 and len({draw for _, draw in keys}) == 4
    images = [trainer.train_set[key][0] for key in keys]
    for a in range(4):
        for b in range(a + 1, 4):
            assert not torch.equal(torch.as_tensor(images[a]), torch.as_tensor(images[b])), "two draws of one sample got the same augmentation"
    # The same draw is the same augmentation (workers, ranks and resumed runs agree).
    assert torch.equal(torch.as_tensor(trainer.train_set[keys[0]][0]), torch.as_tensor(images[0]))


def test_the_final_checkpoint_is_written_before_the_final_validation(tmp_path, monkeypatch):
    trainer = Trainer(tiny_cfg(max_steps=3, val_every=1000), tmp_path, train_sources=[make_toy_samples(8)], val_sources=[make_toy_samples(2, seed=9)], progress=False, log=lambda *a: None)

    def killed(self):
        raise KeyboardInterrupt  # a timeout or Ctrl-C during the (long) validation

    monkeypatch.setattr(Trainer, "task_metrics", killed)
    with pytest.raises(KeyboardInterrupt):
        trainer.run()
    assert read_checkpoint(tmp_path / "last.pt")["step"] == 3


def test_progress_in_a_log_is_plain_lines_that_end_at_the_schedule(tmp_path, capsys):
    trainer = Trainer(tiny_cfg(max_steps=5), tmp_path, train_sources=[make_toy_samples(4)], progress=True, log=lambda *a: None)
    trainer.run()
    err = capsys.readouterr().err
    assert "\r" not in err
    last = [line for line in err.splitlines() if line.startswith("train: ")][-1]
    assert last.startswith("train: 5/5 (100 %) step") and "ETA 0:00:00" in last and "loss=" in last


def test_plain_progress_reports_rate_and_eta():
    import io

    from unified_net.core.progress import progress

    stream = io.StringIO()
    bar = progress("export", total=10, stream=stream, every_s=0.0, unit="frame")
    bar.update(4)
    bar.set_postfix({"file": "a.onnx"})
    bar.update(1)
    lines = stream.getvalue().splitlines()
    assert lines[0].startswith("export: 4/10 (40 %) frame, ") and "ETA " in lines[0]
    assert lines[1].startswith("export: 5/10 (50 %) frame") and lines[1].endswith("file=a.onnx")
    assert progress("x", total=3, enabled=False).update(1) is None


def test_training_writes_a_recording_of_the_run_and_a_resume_rewrites_it_whole(tmp_path):
    """train.rrd, read back: the loss terms and learning rate per step, the validation metrics,
    and validation images with predictions at each validation; after --resume the file holds
    the steps before the interruption too."""
    from test_rerun_log import read_rrd

    cfg = tiny_cfg(max_steps=1, val_every=1)
    Trainer(cfg, tmp_path, train_sources=[make_toy_samples(4)], val_sources=[make_toy_samples(3, seed=9)], progress=False, log=lambda *a: None).run()
    temporal, _ = read_rrd(tmp_path / "train.rrd", timeline="step")
    assert [row["step"] for row in temporal["/train/loss"]] == [1] and [row["step"] for row in temporal["/lr"]] == [1]
    assert any(e.startswith("/train/") and e != "/train/loss" for e in temporal)  # the task terms beside the total
    assert "/val/robot_pose/AP" in temporal and "/val/loss" in temporal
    shown = sorted(e for e in temporal if e.startswith("/val_images/") and e.endswith("/image"))
    assert shown == [f"/val_images/{i}/image" for i in range(3)]
    assert any(e.startswith("/val_images/0/") and e.endswith("robot_pose") for e in temporal)
    # Resumed for one more step: the recording shows both.
    more = tiny_cfg(max_steps=2, val_every=1)
    Trainer(more, tmp_path, train_sources=[make_toy_samples(4)], val_sources=[make_toy_samples(3, seed=9)], progress=False, log=lambda *a: None).run(resume=tmp_path / "last.pt")
    temporal, _ = read_rrd(tmp_path / "train.rrd", timeline="step")
    assert [row["step"] for row in temporal["/train/loss"]] == [1, 2]
