"""A full disk in every writer: each case mounts a small tmpfs inside its temporary folder (root
only; skipped with the reason elsewhere), fills it until little is left, puts a previous output
there, runs the real command and checks the one error line (naming the path and the free
space), the exit code, that the previous file is byte-identical and that no temporary is left."""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
from pathlib import Path

import pytest
from test_hostile_inputs import snapshot

LOG = Path(__file__).resolve().parents[1] / "logs" / "sample_match.mcap"


@pytest.fixture
def small_disk(tmp_path):
    """A 2 MiB tmpfs mounted at tmp_path/disk (its size: small_disk.size(MiB) remounts it)."""
    disk = tmp_path / "disk"
    disk.mkdir()
    mounted = subprocess.run(["mount", "-t", "tmpfs", "-o", "size=2m", "tmpfs", str(disk)], capture_output=True, text=True)
    if mounted.returncode != 0:
        pytest.skip(f"cannot mount a tmpfs at {disk} ({mounted.stderr.strip() or 'not root'}): the full-disk cases need one")
    try:
        yield disk
    finally:
        subprocess.run(["umount", str(disk)], check=True)


def resize(disk: Path, mib: int) -> None:
    subprocess.run(["mount", "-o", f"remount,size={mib}m", str(disk)], check=True)


def fill(disk: Path, leave: int) -> None:
    """Write a filler file so that about `leave` bytes stay free on `disk` (whole pages)."""
    st = os.statvfs(disk)
    with open(disk / "filler", "ab") as f:
        f.write(b"\0" * max(0, st.f_bavail * st.f_frsize - leave))


def cli(args: list[str], cwd: Path) -> subprocess.CompletedProcess:
    env = {**os.environ, "OMP_NUM_THREADS": "1"}
    return subprocess.run([sys.executable, "-m", "unified_net", *args], cwd=cwd, env=env, capture_output=True, text=True, timeout=300)


def assert_disk_full(result: subprocess.CompletedProcess, out: Path) -> None:
    """Exit 2, no traceback, exactly one error line naming `out`, the full disk and the free space."""
    assert result.returncode == 2, result.stderr
    assert "Traceback" not in result.stderr, result.stderr
    errors = [line for line in result.stderr.splitlines() if line.startswith("error:")]
    assert len(errors) == 1, result.stderr
    assert not [line for line in result.stderr.splitlines() if "ERROR" in line or "WARN" in line], result.stderr  # nor rerun's own lines about it
    assert f"{out}: no space left on device (" in errors[0] and f"free in {out.parent})" in errors[0], errors[0]
    assert not [p.name for p in out.parent.iterdir() if ".tmp" in p.name or p.name.endswith(".lock")]


def previous(path: Path, data: bytes = b"the previous output\n") -> bytes:
    path.write_bytes(data)
    return data


# Free space left, and frames: the lock fits, the results do not; rerun is refused below 1 MiB free
# (its file writer can stall when the disk fills at its start) and runs out on the way above it.
INFER_CASES = [("--jsonl", 16 << 10, "4"), ("--mcap-out", 16 << 10, "4"), ("--rrd", 16 << 10, "4"), ("--rrd", 1200 << 10, "15")]


@pytest.mark.parametrize(("flag", "leave", "end"), INFER_CASES)
def test_infer_on_a_full_disk_is_one_line_and_keeps_the_previous_output(small_disk, tiny_ckpt, repo_root, flag, leave, end):
    out = small_disk / ("out" + {"--jsonl": ".jsonl", "--mcap-out": ".mcap", "--rrd": ".rrd"}[flag])
    old = previous(out)
    fill(small_disk, leave)
    before = snapshot(small_disk)
    result = cli(["infer", str(LOG), "--model", str(tiny_ckpt), "--end", end, flag, str(out), "--overwrite", "--threads", "1", "--no-progress"], repo_root)
    assert_disk_full(result, out)
    assert out.read_bytes() == old and snapshot(small_disk) == before


def test_eval_json_on_a_full_disk(small_disk, tmp_path, tiny_ckpt, repo_root):
    data = tmp_path / "synth"
    assert cli(["synth", "--out", str(data), "--count", "2", "--width", "160", "--height", "128", "--no-progress"], repo_root).returncode == 0
    out = small_disk / "metrics.json"
    old = previous(out)
    fill(small_disk, 4096)  # one page: the lock's PID, not the metrics
    before = snapshot(small_disk)
    result = cli(["eval", "--checkpoint", str(tiny_ckpt), "--data", f"synthetic:{data}", "--json", str(out), "--overwrite", "--threads", "1", "--no-progress"], repo_root)
    assert_disk_full(result, out)
    assert out.read_bytes() == old and snapshot(small_disk) == before


def test_export_on_a_full_disk(small_disk, tiny_ckpt, repo_root):
    out = small_disk / "model.onnx"
    old = previous(out)
    fill(small_disk, 64 << 10)
    before = snapshot(small_disk)
    result = cli(["export", "--checkpoint", str(tiny_ckpt), "--out", str(out), "--overwrite", "--no-progress"], repo_root)
    assert_disk_full(result, out)
    assert out.read_bytes() == old and snapshot(small_disk) == before


def test_synth_match_on_a_full_disk_keeps_the_previous_recording(small_disk, tmp_path, repo_root):
    first = tmp_path / "first.mcap"
    assert cli(["synth", "--match", str(first), "--seconds", "0.2", "--width", "160", "--height", "128", "--no-progress"], repo_root).returncode == 0
    out = small_disk / "match.mcap"
    old = previous(out, first.read_bytes())
    fill(small_disk, 16 << 10)
    before = snapshot(small_disk)
    result = cli(["synth", "--match", str(out), "--seconds", "3", "--overwrite", "--no-progress"], repo_root)
    assert_disk_full(result, out)
    assert out.read_bytes() == old and snapshot(small_disk) == before


def test_train_checkpoint_on_a_full_disk_keeps_the_previous_last_pt(small_disk, tmp_path, repo_root):
    """The README's promise: a full disk at a checkpoint write is one line, the previous last.pt untouched."""
    run = tmp_path / "run"
    common = ["--no-progress", "--set", "train.threads=1", "--set", "train.epochs=1"]
    first = cli(["train", "--config", "configs/tiny.yaml", "--out", str(run), "--set", "train.max_steps=1", *common], repo_root)
    assert first.returncode == 0, first.stderr
    resize(small_disk, sum(p.stat().st_size for p in run.iterdir()) // 2**20 + 8)
    shutil.copytree(run, small_disk / "run")
    fill(small_disk, 1 << 20)
    before = snapshot(small_disk)
    result = cli(["train", "--config", "configs/tiny.yaml", "--resume", str(small_disk / "run" / "last.pt"), "--set", "train.max_steps=2", *common], repo_root)
    assert_disk_full(result, small_disk / "run" / "last.pt")
    after = snapshot(small_disk)
    assert after.pop("run/metrics.jsonl").startswith(before.pop("run/metrics.jsonl"))  # rows of the finished step may be added
    assert b"max_steps: 2" in after.pop("run/config.yaml")  # the resumed run's config, as on any resume
    before.pop("run/config.yaml")
    assert after == before and "run/last.pt" in after  # last.pt and best.pt byte-identical


def test_synth_dataset_on_a_full_disk_names_the_free_space_and_leaves_nothing(small_disk, repo_root):
    fill(small_disk, 64 << 10)
    before = snapshot(small_disk)
    result = cli(["synth", "--out", str(small_disk / "ds"), "--count", "20", "--no-progress"], repo_root)
    assert result.returncode == 2 and "Traceback" not in result.stderr, result.stderr
    assert f"{small_disk / 'ds' / 'images'}/" in result.stderr and f"free in {small_disk})" in result.stderr, result.stderr
    assert snapshot(small_disk) == before and sorted(p.name for p in small_disk.iterdir()) == ["filler"]
