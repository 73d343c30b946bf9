"""The task registry: built-in and plugin task types through the entry point group
`unified_net.tasks`, task instances of one type, and what artefacts record of their plugins."""

from __future__ import annotations

import json

import cv2
import numpy as np
import pytest
import torch
import yaml

from unified_net.cli.main import main
from unified_net.core import registry
from unified_net.core.config import ConfigError, load_config, validate_tree
from unified_net.export.onnx_export import onnx_metadata
from unified_net.model.checkpoint import load_model, read_checkpoint, save_checkpoint
from unified_net.model.network import UnifiedNet

TINY = {"model": {"planes": 16, "input": {"height": 64, "width": 64, "test_short_side": 64}}, "tasks": {"ball_goal": {}}}


def tree(**tasks):
    return {**yaml.safe_load(yaml.safe_dump(TINY)), "tasks": tasks}


def test_the_built_in_tasks_come_through_the_projects_entry_points():
    types = registry.task_types()
    assert {"ball_goal", "field_lines", "robot_pose"} <= set(types)
    for name in ("ball_goal", "field_lines", "robot_pose"):
        assert types[name].distribution == "unified-net" and types[name].target.startswith(f"tasks.{name}:")
        assert types[name].cls.__module__ == f"tasks.{name}"


def test_two_instances_of_one_type_need_no_code(tmp_path):
    cfg = validate_tree(tree(ball={"type": "ball_goal", "classes": ["ball"]}, posts={"type": "ball_goal", "classes": ["goalpost"], "threshold": 0.4}))
    assert cfg.tasks["ball"]["type"] == cfg.tasks["posts"]["type"] == "ball_goal" and cfg.tasks["posts"]["threshold"] == 0.4
    model = UnifiedNet(cfg)
    out = model.eval()(torch.zeros(1, 3, 64, 64))
    assert out["ball.heatmap"].shape[1] == 1 and out["posts.heatmap"].shape[1] == 1
    save_checkpoint(tmp_path / "two.pt", model, cfg)
    meta = read_checkpoint(tmp_path / "two.pt")["metadata"]
    assert (meta["posts"]["type"], meta["posts"]["distribution"], meta["posts"]["classes"]) == ("ball_goal", "unified-net", ["goalpost"])
    # a config written before types existed (no `type`) loads as the type of its name
    assert validate_tree(tree(ball_goal={"threshold": 0.2})).tasks["ball_goal"]["type"] == "ball_goal"


def test_an_unknown_type_names_the_file_and_the_installed_types(tmp_path):
    path = tmp_path / "cfg.yaml"
    path.write_text(yaml.safe_dump(tree(marks={"type": "line_markz"})))
    with pytest.raises(ConfigError) as err:
        load_config(path)
    msg = str(err.value)
    assert str(path) in msg and "tasks.marks" in msg and "'line_markz'" in msg and "ball_goal, field_lines, robot_pose" in msg and "\n" not in msg
    with pytest.raises(ConfigError, match="type must be the name of a task type"):
        validate_tree(tree(marks={"type": 3}))


def test_a_plugin_that_fails_to_import_is_named_and_the_others_still_load(task_plugin, tmp_path):
    task_plugin({"broken": "no_such_module_here:Task"}, distribution="unified-net-broken", version="2.0")
    with pytest.raises(ConfigError) as err:
        validate_tree(tree(broken={}))
    msg = str(err.value)
    assert "'broken'" in msg and "no_such_module_here:Task" in msg and "unified-net-broken 2.0" in msg and "ModuleNotFoundError" in msg
    assert validate_tree(tree(ball_goal={})).tasks["ball_goal"]["type"] == "ball_goal"


def test_one_name_from_two_distributions_is_refused(task_plugin):
    task_plugin({"ball_goal": "somewhere_else:BallTask"}, distribution="unified-net-rival")
    with pytest.raises(ConfigError, match="offered by two distributions, unified-net-rival and unified-net "):
        validate_tree(tree(ball_goal={}))


def test_a_model_whose_plugin_is_missing_names_the_package_to_install(task_plugin, tmp_path, capsys):
    # A plugin type that reuses the built-in ball task's class: installed, a model is saved with it.
    site = task_plugin({"corner_flags": "tasks.ball_goal:BallGoalTask"}, distribution="unified-net-corner-flags", version="1.2.3")
    cfg = validate_tree(tree(flags={"type": "corner_flags", "classes": ["ball"]}))
    save_checkpoint(tmp_path / "flags.pt", UnifiedNet(cfg), cfg)
    recorded = read_checkpoint(tmp_path / "flags.pt")["metadata"]["flags"]
    assert (recorded["type"], recorded["distribution"], recorded["version"]) == ("corner_flags", "unified-net-corner-flags", "1.2.3")
    onnx_tasks = json.loads(onnx_metadata(cfg, "cpu-friendly", (64, 64))["unified_net.tasks"])
    assert onnx_tasks["flags"]["distribution"] == "unified-net-corner-flags"
    assert load_model(tmp_path / "flags.pt")[1].tasks["flags"]["type"] == "corner_flags"

    task_plugin.uninstall(site)  # the plugin is gone
    with pytest.raises(ConfigError) as err:
        load_model(tmp_path / "flags.pt")
    assert "comes from the plugin unified-net-corner-flags 1.2.3, which is not installed here: pip install unified-net-corner-flags" in str(err.value)
    assert str(tmp_path / "flags.pt") in str(err.value)
    (tmp_path / "frames").mkdir()
    cv2.imwrite(str(tmp_path / "frames" / "0.png"), np.zeros((64, 64, 3), np.uint8))
    assert main(["infer", str(tmp_path / "frames"), "--model", str(tmp_path / "flags.pt"), "--jsonl", str(tmp_path / "o.jsonl"), "--no-progress"]) != 0
    err_lines = [line for line in capsys.readouterr().err.splitlines() if line.strip()]
    assert len(err_lines) == 1 and "pip install unified-net-corner-flags" in err_lines[0]
