"""Nothing a user already has is lost: outputs never equal to an input, existing files and
folders replaced only with --overwrite (or continued with --resume), outputs complete or
absent, and SIGTERM handled as SIGINT. Real parts throughout: the committed MCAP log, a real
tiny checkpoint, real rendered datasets, real ONNX files, the real CLI (in process, or as a
subprocess where a signal must reach it)."""

from __future__ import annotations

import json
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
import torch
import yaml

from unified_net.cli.main import main
from unified_net.core.config import SourceConfig, load_config
from unified_net.core.outputs import stale_temps
from unified_net.model.checkpoint import read_checkpoint, save_checkpoint
from unified_net.model.network import UnifiedNet
from unified_net.synth.dataset import COMPLETE_FILE, load_synthetic
from unified_net.synth.field import SynthError


@pytest.fixture(scope="module")
def tiny_ckpt(tmp_path_factory, repo_root) -> Path:
    cfg = load_config(repo_root / "configs" / "tiny.yaml")
    torch.manual_seed(0)
    path = tmp_path_factory.mktemp("model") / "tiny.pt"
    save_checkpoint(path, UnifiedNet(cfg).eval(), cfg)
    return path


@pytest.fixture()
def log_copy(tmp_path, repo_root) -> Path:
    """The committed sample match (real JPEG frames), copied so that a failure cannot hurt it."""
    path = tmp_path / "match.mcap"
    path.write_bytes((repo_root / "logs" / "sample_match.mcap").read_bytes())
    return path


def one_error_line(capsys) -> str:
    err = capsys.readouterr().err.strip()
    assert "Traceback" not in err and len(err.splitlines()) == 1, err
    return err


# ----------------------------------------------------------------------------- infer


def test_infer_refuses_an_output_over_its_input(log_copy, tiny_ckpt, capsys):
    before = log_copy.read_bytes()
    assert main(["infer", str(log_copy), "--model", str(tiny_ckpt), "--mcap-out", str(log_copy), "--overwrite", "--no-progress"]) == 2
    assert one_error_line(capsys) == f"error: --mcap-out {log_copy}: is the input {log_copy}; write the output elsewhere"
    assert log_copy.read_bytes() == before


def test_infer_refuses_two_outputs_on_one_path(log_copy, tiny_ckpt, tmp_path, capsys):
    out = tmp_path / "both.out"
    assert main(["infer", str(log_copy), "--model", str(tiny_ckpt), "--jsonl", str(out), "--mcap-out", str(out), "--no-progress"]) == 2
    assert one_error_line(capsys) == f"error: --mcap-out {out}: the same path as --jsonl; give each output its own file"
    assert not out.exists()


def test_infer_replaces_an_existing_output_only_with_overwrite(log_copy, tiny_ckpt, tmp_path, capsys):
    jsonl = tmp_path / "old.jsonl"
    jsonl.write_text('{"kept": true}\n')
    args = ["infer", str(log_copy), "--model", str(tiny_ckpt), "--jsonl", str(jsonl), "--end", "0.5", "--no-progress"]
    assert main(args) == 2
    assert one_error_line(capsys) == f"error: --jsonl {jsonl}: already exists (pass --overwrite to replace it)"
    assert jsonl.read_text() == '{"kept": true}\n'
    assert main(args + ["--overwrite"]) == 0
    rows = [json.loads(line) for line in jsonl.read_text().splitlines()]
    assert rows and all("topic" in r for r in rows)
    assert not stale_temps(tmp_path)


def test_infer_refuses_a_folder_or_an_unwritable_place_before_the_run(log_copy, tiny_ckpt, tmp_path, capsys):
    folder = tmp_path / "a_folder"
    folder.mkdir()
    assert main(["infer", str(log_copy), "--model", str(tiny_ckpt), "--jsonl", str(folder), "--no-progress"]) == 2
    assert one_error_line(capsys) == f"error: --jsonl {folder}: is a folder; give a file name"
    blocker = tmp_path / "a_file"
    blocker.write_text("in the way")
    assert main(["infer", str(log_copy), "--model", str(tiny_ckpt), "--rrd", str(blocker / "x.rrd"), "--no-progress"]) == 2
    assert one_error_line(capsys) == f"error: --rrd {blocker / 'x.rrd'}: cannot write into {blocker}"
    assert blocker.read_text() == "in the way"


def test_infer_without_outputs_or_frames_warns(log_copy, tiny_ckpt, capsys):
    assert main(["infer", str(log_copy), "--model", str(tiny_ckpt), "--start", "1000", "--no-progress"]) == 0
    err = capsys.readouterr().err
    # said first, before the log is read (it used to come after the whole log was processed)
    assert err.splitlines()[0] == "warning: no output requested (--rrd, --jsonl, --mcap-out or a live viewer): the results are only counted"
    assert "warning: no frame was processed (no frame in the chosen window, topics and --every)" in err


@pytest.mark.parametrize("flag,value,problem", [
    ("--end", "inf", "must be a finite number of seconds >= 0, got inf"),
    ("--threads", "-2", "must be in 1..1024 threads, got -2"),
    ("--every", "0", "must be at least 1, got 0"),
])
def test_infer_numbers_are_checked(log_copy, flag, value, problem, capsys):
    with pytest.raises(SystemExit) as exit_info:
        main(["infer", str(log_copy), flag, value])
    assert exit_info.value.code == 2
    assert f"argument {flag}: {problem}" in capsys.readouterr().err


# ----------------------------------------------------------------------------- eval / export


def test_eval_json_is_refused_before_the_evaluation(tiny_ckpt, tmp_path, capsys):
    out = tmp_path / "metrics.json"
    out.write_text("{}\n")
    # The data spec names nothing that exists: the refusal comes before it is looked at.
    assert main(["eval", "--checkpoint", str(tiny_ckpt), "--data", f"synthetic:{tmp_path / 'nothing'}", "--json", str(out), "--no-progress"]) == 2
    assert one_error_line(capsys) == f"error: --json {out}: already exists (pass --overwrite to replace it)"
    assert out.read_text() == "{}\n"
    assert main(["eval", "--checkpoint", str(tiny_ckpt), "--json", str(tiny_ckpt), "--overwrite", "--no-progress"]) == 2
    assert one_error_line(capsys) == f"error: --json {tiny_ckpt}: is the input {tiny_ckpt}; write the output elsewhere"


def test_export_replaces_only_with_overwrite_and_writes_one_file(tiny_ckpt, tmp_path, capsys):
    out = tmp_path / "model.onnx"
    out.write_bytes(b"a previous good model")
    assert main(["export", "--checkpoint", str(tiny_ckpt), "--out", str(out)]) == 2
    assert one_error_line(capsys) == f"error: --out {out}: already exists (pass --overwrite to replace it)"
    assert out.read_bytes() == b"a previous good model"
    assert main(["export", "--checkpoint", str(tiny_ckpt), "--out", str(out), "--overwrite"]) == 0
    import onnx

    onnx.checker.check_model(onnx.load(str(out)))
    assert sorted(p.name for p in tmp_path.iterdir()) == ["model.onnx"]  # no model.onnx.data, no temporaries


# ----------------------------------------------------------------------------- synth


def test_synth_never_writes_into_someone_elses_folder(tmp_path, capsys):
    theirs = tmp_path / "photos"
    (theirs / "images").mkdir(parents=True)
    (theirs / "images" / "000000.jpg").write_bytes(b"my holiday")
    for extra in ([], ["--overwrite"]):
        assert main(["synth", "--out", str(theirs), "--count", "2", "--width", "64", "--height", "48", "--no-progress", *extra]) == 2
        err = one_error_line(capsys)
        assert str(theirs) in err and ("already exists" in err if not extra else "not a dataset written by `unified-net synth`" in err)
    assert (theirs / "images" / "000000.jpg").read_bytes() == b"my holiday"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["photos"]


def test_synth_overwrite_replaces_a_dataset_whole_and_the_loader_wants_the_marker(tmp_path):
    ds = tmp_path / "ds"
    assert main(["synth", "--out", str(ds), "--count", "2", "--seed", "1", "--width", "64", "--height", "48", "--no-progress"]) == 0
    assert main(["synth", "--out", str(ds), "--count", "3", "--seed", "2", "--width", "64", "--height", "48", "--no-progress"]) == 2
    assert main(["synth", "--out", str(ds), "--count", "3", "--seed", "2", "--width", "64", "--height", "48", "--no-progress", "--overwrite"]) == 0
    assert json.loads((ds / "annotations.json").read_text())["info"]["seed"] == 2
    assert len(list((ds / "images").iterdir())) == 3 and (ds / COMPLETE_FILE).is_file()
    assert sorted(p.name for p in tmp_path.iterdir()) == ["ds"]  # the old dataset and the staging folder are gone
    assert len(load_synthetic(SourceConfig(kind="synthetic", path=str(ds)))) == 3
    (ds / COMPLETE_FILE).unlink()  # as a folder copied before its writing finished
    with pytest.raises(SynthError, match=f"{ds}: incomplete synthetic dataset"):
        load_synthetic(SourceConfig(kind="synthetic", path=str(ds)))


def test_synth_match_replaces_a_recording_only_with_overwrite(log_copy, capsys):
    before = log_copy.read_bytes()
    args = ["synth", "--match", str(log_copy), "--seconds", "0.5", "--fps", "4", "--width", "64", "--height", "48", "--no-progress"]
    assert main(args) == 2
    assert one_error_line(capsys) == f"error: --match {log_copy}: already exists (pass --overwrite to replace it)"
    assert log_copy.read_bytes() == before
    assert main(args + ["--overwrite"]) == 0
    assert log_copy.read_bytes() != before and not stale_temps(log_copy.parent)


@pytest.mark.parametrize("flag,value", [("--seconds", "inf"), ("--width", "100000"), ("--fps", "nan")])
def test_synth_numbers_are_checked(tmp_path, flag, value, capsys):
    args = {"--seconds": "1", "--width": "64", "--fps": "4"} | {flag: value}
    assert main(["synth", "--match", str(tmp_path / "m.mcap"), *[x for kv in args.items() for x in kv], "--height", "48", "--no-progress"]) == 2
    assert flag in one_error_line(capsys)
    assert list(tmp_path.iterdir()) == []


# ----------------------------------------------------------------------------- train

RUN_CONFIG = {
    "model": {"planes": 16, "input": {"height": 64, "width": 64, "test_short_side": 64}},
    "tasks": {"robot_pose": {"s2_planes": 8}, "ball_goal": {}, "field_lines": {}},
    "data": {"train": [{"kind": "synthetic", "path": "generate", "options": {"count": 4, "seed": 0, "width": 96, "height": 64}}],
             "augment": {"enabled": False}},
    "train": {"epochs": 1, "batch_size": 2, "threads": 1, "seed": 0},
}


def test_train_refuses_a_finished_run_without_resume_or_overwrite(tmp_path, capsys):
    cfg = tmp_path / "run.yaml"
    cfg.write_text(yaml.safe_dump(RUN_CONFIG))
    run = tmp_path / "run"
    base = ["train", "--config", str(cfg), "--out", str(run), "--no-progress"]
    assert main(base) == 0
    capsys.readouterr()
    before = {p.name: p.read_bytes() for p in run.iterdir()}
    assert main(base) == 2
    assert one_error_line(capsys) == (f"error: {run}: already holds a run (config.yaml, metrics.jsonl, last.pt, best.pt, train.rrd); "
                                      "pass --resume to continue it or --overwrite to start again from scratch")
    assert {p.name: p.read_bytes() for p in run.iterdir()} == before
    assert main(base + ["--overwrite"]) == 0
    steps = [json.loads(line)["step"] for line in (run / "metrics.jsonl").read_text().splitlines()]
    assert steps == [1, 2]  # one run's rows, not two runs appended
    assert read_checkpoint(run / "last.pt")["step"] == 2


# ----------------------------------------------------------------------------- SIGTERM


def _wait_for(predicate, proc, what: str, limit_s: float = 120) -> None:
    deadline = time.time() + limit_s
    while not predicate():
        assert proc.poll() is None, f"the command ended before {what}: " + proc.communicate()[1].decode()
        assert time.time() < deadline, f"no {what} within {limit_s} s"
        time.sleep(0.02)


def _cli(repo_root, *args) -> subprocess.Popen:
    return subprocess.Popen([sys.executable, "-m", "unified_net", *args], cwd=repo_root, stdout=subprocess.PIPE, stderr=subprocess.PIPE)


def test_sigterm_during_infer_keeps_valid_outputs_of_the_frames_done(log_copy, tiny_ckpt, tmp_path, repo_root):
    out = tmp_path / "out"
    proc = _cli(repo_root, "infer", str(log_copy), "--model", str(tiny_ckpt), "--jsonl", str(out / "m.jsonl"), "--rrd", str(out / "m.rrd"), "--no-progress")

    def a_line_written() -> bool:
        temps = list(out.glob(".m.*.tmp.jsonl")) if out.is_dir() else []
        return bool(temps) and temps[0].read_text().count("\n") >= 1

    _wait_for(a_line_written, proc, "a first result line")
    proc.send_signal(signal.SIGTERM)
    _, err = proc.communicate(timeout=120)
    assert proc.returncode == 128 + signal.SIGTERM, err.decode()
    assert "interrupted: outputs hold the frames processed so far" in err.decode()
    assert sorted(p.name for p in out.iterdir()) == ["m.jsonl", "m.rrd"]  # no temporaries left
    rows = [json.loads(line) for line in (out / "m.jsonl").read_text().splitlines()]
    assert 1 <= len(rows) < 90


def test_sigterm_during_train_stops_cleanly_at_a_checkpoint(tmp_path, repo_root):
    cfg = tmp_path / "run.yaml"
    cfg.write_text(yaml.safe_dump(RUN_CONFIG | {"train": {**RUN_CONFIG["train"], "epochs": 1000, "checkpoint_every_steps": 1}}))
    run = tmp_path / "run"
    proc = _cli(repo_root, "train", "--config", str(cfg), "--out", str(run), "--no-progress")
    _wait_for(lambda: (run / "last.pt").is_file(), proc, "a checkpoint")
    proc.send_signal(signal.SIGTERM)
    out, err = proc.communicate(timeout=120)
    assert proc.returncode == 128 + signal.SIGTERM, err.decode()
    assert err.decode().strip().splitlines()[-1] == "interrupted (SIGTERM)"
    assert f"The last good checkpoint is {run / 'last.pt'}" in out.decode()
    assert read_checkpoint(run / "last.pt")["step"] >= 1 and not stale_temps(run)


def test_a_kill_during_export_leaves_the_previous_model_as_it_was(tiny_ckpt, tmp_path, repo_root):
    """SIGKILL (no handler runs) while the new model is being written: the previous file is
    untouched, because export writes a temporary beside it and renames it into place last."""
    out = tmp_path / "model.onnx"
    out.write_bytes(b"a previous good model")
    proc = _cli(repo_root, "export", "--checkpoint", str(tiny_ckpt), "--out", str(out), "--overwrite")
    _wait_for(lambda: any(p.name != "model.onnx" for p in tmp_path.iterdir()), proc, "the temporary of the new model")
    proc.kill()
    proc.communicate(timeout=60)
    assert proc.returncode == -signal.SIGKILL
    assert out.read_bytes() == b"a previous good model"


def test_sigterm_during_synth_leaves_no_half_dataset(tmp_path, repo_root):
    ds = tmp_path / "ds"
    proc = _cli(repo_root, "synth", "--out", str(ds), "--count", "100000", "--width", "64", "--height", "48", "--no-progress")
    _wait_for(lambda: any(tmp_path.glob(".ds.*.tmp/images/000001.jpg")), proc, "a rendered image")
    proc.send_signal(signal.SIGTERM)
    _, err = proc.communicate(timeout=120)
    assert proc.returncode == 128 + signal.SIGTERM, err.decode()
    assert list(tmp_path.iterdir()) == []
