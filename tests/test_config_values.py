"""Config values, not only keys, are checked at load: each bad value is one line naming the
file and the key, before any data is read or anything is written (real configs/tiny.yaml);
every config shipped in configs/ loads."""

from __future__ import annotations

import pytest

from unified_net.cli.main import main
from unified_net.core.config import load_config
from unified_net.model.network import build_model


@pytest.mark.parametrize("override,problem", [
    ("train.val_every=0", "train.val_every: Input should be greater than or equal to 1"),
    ("train.batch_size=-4", "train.batch_size: Input should be greater than or equal to 1"),
    ("train.batch_size=0", "train.batch_size: Input should be greater than or equal to 1"),
    ("train.grad_clip=-1", "train.grad_clip: Input should be greater than 0"),
    ("train.max_steps=0", "train.max_steps: Input should be greater than or equal to 1"),
    ("train.epochs=0", "train.epochs: Input should be greater than or equal to 1"),
    ("train.lr=.nan", "train.lr: Input should be a finite number"),
    ("train.device=banana", "train.device: String should match pattern"),
    ("train.threads=-1", "train.threads: Input should be greater than or equal to 1"),
    ("model.planes=0", "model.planes: Input should be greater than 0"),
    ("model.input.test_short_side=0", "model.input.test_short_side: Input should be greater than 0"),
    ("model.input.height=100", "model.input.height: must be a positive multiple of 32, got 100"),
    ("data.train.0.weight=-1", "data.train.0.weight: Input should be greater than or equal to 0"),
    ("data.max_bad_fraction=2", "data.max_bad_fraction: Input should be less than or equal to 1"),
    ("train.best_metric=pose.AP", "train.best_metric 'pose.AP': must be 'loss' or a metric of a configured task (robot_pose, ball_goal, field_lines)"),
])
def test_bad_values_are_one_line_naming_file_and_key(repo_root, tmp_path, capsys, override, problem):
    cfg = repo_root / "configs" / "tiny.yaml"
    out = tmp_path / "run"
    rc = main(["train", "--config", str(cfg), "--set", override, "--out", str(out), "--no-progress"])
    err = capsys.readouterr().err.strip()
    assert rc == 2
    assert "Traceback" not in err and len(err.splitlines()) == 1, err
    assert err.startswith(f"error: {cfg}: invalid config: {problem}"), err
    assert not out.exists()  # refused before the run folder was made


def test_a_misspelt_metric_of_a_task_stops_at_the_first_validation(repo_root, tmp_path, capsys):
    out = tmp_path / "run"
    val = "[{kind: synthetic, path: generate, options: {count: 2, seed: 1, width: 64, height: 48}}]"
    rc = main(["train", "--config", str(repo_root / "configs" / "tiny.yaml"), "--out", str(out), "--no-progress",
               "--set", "train.max_steps=1", "--set", "train.best_metric=robot_pose.APP", "--set", f"data.val={val}",
               "--set", "data.train.0.options.count=4"])
    assert rc == 2
    err = capsys.readouterr().err.strip()
    assert err.startswith("error: train.best_metric 'robot_pose.APP': validation produces no such metric; it produces: ") and "robot_pose.AP," in err, err
    assert err.endswith(f"The last good checkpoint is {out / 'last.pt'}") and len(err.splitlines()) == 1
    assert (out / "last.pt").is_file() and not (out / "best.pt").exists()  # no best.pt chosen by a metric that is not there


@pytest.mark.parametrize("override,problem", [
    ("data.train.7.weight=1", "data.train.7.weight names no place in the config"),
    ("train.lr=[1, 2", "the value is not valid YAML"),
])
def test_bad_overrides_are_one_line(repo_root, capsys, override, problem):
    assert main(["train", "--config", str(repo_root / "configs" / "tiny.yaml"), "--set", override]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and err.startswith(f"error: --set {override!r}: ") and problem in err, err


def test_a_config_that_is_not_utf8_is_named(tmp_path, capsys):
    cfg = tmp_path / "latin1.yaml"
    cfg.write_bytes("tasks: {robot_pose: {}}\n# Größe\n".encode("latin-1"))
    assert main(["train", "--config", str(cfg)]) == 2
    assert capsys.readouterr().err.strip() == f"error: {cfg}: not UTF-8 text (byte 28); a config is a YAML text file"


@pytest.mark.parametrize(
    "task, key, value",
    [
        ("ball_goal", "weight", -1.0),
        ("ball_goal", "threshold", 1.5),
        ("ball_goal", "threshold", {"ball": -0.1}),
        ("ball_goal", "sigma", {"ball": 0.0}),
        ("robot_pose", "peak_threshold", 2.0),
        ("robot_pose", "sigma", 0.0),
        ("robot_pose", "top_k", 0),
        ("robot_pose", "s2_planes", 0),
        ("field_lines", "weight", float("nan")),
    ],
)
def test_task_option_values_are_checked_naming_the_key(task, key, value):
    from unified_net.core.config import ConfigError, validate_tree

    with pytest.raises(ConfigError, match=rf"^cfg\.yaml: invalid config: tasks\.{task}\.{key}: "):
        validate_tree({"tasks": {task: {key: value}}}, "cfg.yaml")


def test_every_shipped_config_loads_and_its_fresh_prefixes_name_modules(repo_root):
    configs = sorted((repo_root / "configs").glob("*.yaml"))
    assert len(configs) >= 4, configs
    for path in configs:
        cfg = load_config(path)
        if cfg.train.init_fresh:
            names = [n for n, _ in build_model(cfg).named_parameters()]
            for prefix in cfg.train.init_fresh:  # a misspelt prefix would silently load the old head
                assert any(n.startswith(prefix + ".") for n in names), (path.name, prefix)
