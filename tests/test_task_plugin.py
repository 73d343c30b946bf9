"""A task plugin from outside the project (tests/plugins/line_marks, a package of its own with a
`unified_net.tasks` entry point), installed with pip into a temporary folder and run through
the stock `unified-net` command only: train, tune, eval, infer (JSON lines, rerun, annotated
MCAP), export (FP32 and INT8) and infer with the .onnx. What it learnt is checked against the
renderer's truth (the marks of the synthetic scenes it trained and is validated on)."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest
from foxglove_schemas_protobuf.ImageAnnotations_pb2 import ImageAnnotations
from mcap.reader import make_reader
from test_rerun_log import read_rrd

REPO = Path(__file__).resolve().parents[1]
PLUGIN = REPO / "tests" / "plugins" / "line_marks"
LOG = REPO / "logs" / "sample_match.mcap"


@pytest.fixture(scope="module")
def plugin_env(tmp_path_factory):
    """The plugin pip-installed into a folder of its own, that folder on PYTHONPATH."""
    site = tmp_path_factory.mktemp("plugin_site")
    build = tmp_path_factory.mktemp("plugin_src") / "line_marks"
    # A copy of the source: setuptools writes build/ and .egg-info beside it.
    subprocess.run(["cp", "-r", str(PLUGIN), str(build)], check=True)
    pip = [sys.executable, "-m", "pip", "install", "--quiet", "--no-deps", "--no-build-isolation", "--no-index", "--target", str(site), str(build)]
    done = subprocess.run(pip, capture_output=True, text=True)
    assert done.returncode == 0, done.stdout + done.stderr
    return {**os.environ, "PYTHONPATH": str(site), "OMP_NUM_THREADS": "2"}


def cli(env, *args, timeout=900):
    done = subprocess.run([sys.executable, "-m", "unified_net", *map(str, args)], cwd=REPO, env=env, capture_output=True, text=True, timeout=timeout)
    assert done.returncode == 0, f"unified-net {' '.join(map(str, args))}\n{done.stdout}\n{done.stderr}"
    return done.stdout + done.stderr


@pytest.fixture(scope="module")
def trained(plugin_env, tmp_path_factory):
    run = tmp_path_factory.mktemp("line_marks_run")
    out = cli(plugin_env, "train", "--config", PLUGIN / "config.yaml", "--out", run, "--no-progress", "--overwrite")
    return run, out


def test_the_plugin_is_named_nowhere_in_the_project():
    hits = [str(p) for folder in ("unified_net", "heads", "tasks") for p in (REPO / folder).rglob("*.py") if "line_marks" in p.read_text()]
    assert hits == []


def test_the_plugin_trains_tunes_and_evaluates_through_the_stock_command(plugin_env, trained):
    run, out = trained
    assert "line_marks: loss" in out and "validation at step 130: line_marks.F1 = " in out
    cli(plugin_env, "tune", "--checkpoint", run / "best.pt", "--out", run / "tuned.pt", "--no-progress")
    report = cli(plugin_env, "eval", "--checkpoint", run / "tuned.pt", "--json", run / "eval.json", "--no-progress")
    assert "line_marks (field marks):" in report
    metrics = json.loads((run / "eval.json").read_text())
    marks = metrics["line_marks"]
    # against the renderer's marks on the validation scenes: most found, few invented
    assert marks["F1"] >= 0.6 and marks["precision"] >= 0.6, marks
    assert set(marks["per_class"]) == {"L", "T", "X"} and sum(m["tp"] for m in marks["per_class"].values()) >= 10
    assert {"ball_goal", "field_lines", "robot_pose"} <= set(metrics)
    read = "import json, sys, torch; print(json.dumps(torch.load(sys.argv[1], weights_only=True)['config']['tasks']['line_marks']))"
    tuned = json.loads(subprocess.run([sys.executable, "-c", read, run / "tuned.pt"], capture_output=True, text=True, check=True, env=plugin_env).stdout)
    assert tuned["type"] == "line_marks" and 0.05 <= tuned["threshold"] <= 0.95


def test_the_plugin_infers_a_log_to_every_writer_and_exports(plugin_env, trained, tmp_path):
    run, _ = trained
    jsonl, rrd, mcap = tmp_path / "torch.jsonl", tmp_path / "m.rrd", tmp_path / "m.mcap"
    cli(plugin_env, "infer", LOG, "--model", run / "best.pt", "--jsonl", jsonl, "--rrd", rrd, "--mcap-out", mcap, "--threads", "2", "--no-progress")
    lines = [json.loads(line) for line in jsonl.read_text().splitlines()]
    assert len(lines) == 90 and all(isinstance(line["line_marks"], list) for line in lines)
    assert any(line["line_marks"] for line in lines) and all({"kind", "score", "x", "y"} <= set(m) for line in lines for m in line["line_marks"])
    assert all(m["kind"] in "LTX" for line in lines for m in line["line_marks"])
    assert all("detections" in line and "robots" in line for line in lines)
    temporal, _ = read_rrd(rrd)
    marks_entities = [path for path in temporal if path.endswith("/line_marks")]
    assert marks_entities and len(temporal[marks_entities[0]]) == 90
    annotations = [ImageAnnotations.FromString(m.data) for _, c, m in make_reader(open(mcap, "rb")).iter_messages() if c.topic.endswith("/annotations")]
    assert len(annotations) == 90
    assert [len(a.circles) for a in annotations] == [len(line["detections"]) + len(line["line_marks"]) for line in lines]  # the marks drawn too

    onnx, int8 = tmp_path / "m.onnx", tmp_path / "m_int8.onnx"
    cli(plugin_env, "export", "--checkpoint", run / "best.pt", "--out", onnx)
    cli(plugin_env, "export", "--checkpoint", run / "best.pt", "--out", int8, "--int8", "--calib-frames", "8")
    for model in (onnx, int8):
        out = tmp_path / f"{model.stem}.jsonl"
        cli(plugin_env, "infer", LOG, "--model", model, "--jsonl", out, "--threads", "2", "--no-progress")
        got = [json.loads(line) for line in out.read_text().splitlines()]
        assert len(got) == 90 and all("line_marks" in line for line in got)
    # the FP32 graph finds what the torch model finds (same parser)
    torch_marks = sum(len(line["line_marks"]) for line in lines)
    onnx_marks = sum(len(json.loads(line)["line_marks"]) for line in (tmp_path / "m.jsonl").read_text().splitlines())  # the FP32 graph's
    assert abs(onnx_marks - torch_marks) <= max(2, 0.05 * torch_marks)


def test_without_the_plugin_the_model_names_the_package_to_install(trained, tmp_path):
    run, _ = trained
    env = {k: v for k, v in os.environ.items() if k != "PYTHONPATH"}
    args = ["infer", str(LOG), "--model", str(run / "best.pt"), "--jsonl", str(tmp_path / "x.jsonl"), "--no-progress"]
    done = subprocess.run([sys.executable, "-m", "unified_net", *args], cwd=REPO, env=env, capture_output=True, text=True)
    assert done.returncode != 0
    assert "comes from the plugin unified-net-line-marks 0.1.0, which is not installed here: pip install unified-net-line-marks" in done.stderr
