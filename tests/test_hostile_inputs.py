"""Hostile inputs: each case builds its file in a temporary folder, runs the real command in a
subprocess under a resource limit, and checks the one-line refusal, the exit code, the peak
memory and that every file that existed before is byte-identical after."""

from __future__ import annotations

import json
import os
import struct
import subprocess
import sys
from pathlib import Path

import cv2
import numpy as np
import pytest

from unified_net.io import image_limits

ADDRESS_SPACE = 6 << 30  # a runaway allocation fails instead of taking the machine
PEAK_RSS_LIMIT = 1 << 30


# Runs the command as its only child, under the limit, and prints that child's peak RSS (KiB)
# last on stderr: the test process's own RUSAGE_CHILDREN would include every earlier test's.
MEASURE = """
import resource, subprocess, sys
limit = lambda: resource.setrlimit(resource.RLIMIT_AS, ({0}, {0}))
code = subprocess.run(sys.argv[1:], preexec_fn=limit).returncode
print("peak-rss-kib", resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss, file=sys.stderr)
sys.exit(code)
"""


def run_limited(args: list[str], cwd: Path) -> tuple[subprocess.CompletedProcess, int]:
    """`python -m unified_net ARGS` under an address-space limit -> (result, its peak RSS in bytes)."""
    env = {**os.environ, "OMP_NUM_THREADS": "1"}
    cmd = [sys.executable, "-c", MEASURE.format(ADDRESS_SPACE), sys.executable, "-m", "unified_net", *args]
    result = subprocess.run(cmd, cwd=cwd, env=env, capture_output=True, text=True, timeout=300)
    lines = result.stderr.splitlines()
    peak = int(lines[-1].split()[1]) * 1024
    return subprocess.CompletedProcess(result.args, result.returncode, result.stdout, "\n".join(lines[:-1])), peak


def snapshot(folder: Path) -> dict[str, bytes]:
    return {str(p.relative_to(folder)): p.read_bytes() for p in sorted(folder.rglob("*")) if p.is_file()}


def jpeg_declaring(width: int, height: int, tem: bool) -> bytes:
    """A real 64x48 JPEG whose start-of-frame declares width x height; `tem`: a TEM marker (FF 01,
    no length field) right after SOI, which a marker walk that expects a length misreads."""
    data = bytearray(cv2.imencode(".jpg", np.full((48, 64, 3), 90, np.uint8))[1].tobytes())
    sof = bytes(data).index(b"\xff\xc0")
    data[sof + 5 : sof + 9] = struct.pack(">HH", height, width)
    return bytes(data[:2] + b"\xff\x01" + data[2:]) if tem else bytes(data)


def test_a_tem_marker_does_not_skip_the_pixel_limit():
    for tem in (False, True):
        data = jpeg_declaring(16000, 16000, tem)
        assert image_limits.encoded_size(data) == (16000, 16000)
        try:
            image_limits.decode(data)
        except image_limits.ImageTooLarge as err:
            assert "16000x16000 = 256 MP is above the limit of 50 MP" in str(err)
        else:
            raise AssertionError("a 256 MP JPEG was decoded")
    small = jpeg_declaring(64, 48, tem=True)
    assert image_limits.decode(small).shape == (48, 64, 3)


def test_a_jpeg_whose_header_cannot_be_walked_is_sized_by_the_decoder():
    data = bytearray(jpeg_declaring(64, 48, tem=False))
    app = bytes(data).index(b"\xff\xe0")
    data[app + 1] = 0x02  # a reserved marker libjpeg skips by its length, which the walk does not know
    data = bytes(data)
    assert image_limits.image_size(data) is not None and image_limits.image_size(data)[0] >= 64
    assert image_limits.decode(b"not an image at all") is None


def test_infer_skips_a_256_mp_jpeg_behind_a_tem_marker_in_bounded_memory(tmp_path, repo_root):
    frames = tmp_path / "frames"
    frames.mkdir()
    cv2.imwrite(str(frames / "0001.jpg"), np.full((480, 640, 3), 90, np.uint8))
    (frames / "0002.jpg").write_bytes(jpeg_declaring(16000, 16000, tem=True))
    before = snapshot(frames)
    result, peak = run_limited(["infer", str(frames), "--jsonl", str(tmp_path / "out.jsonl"), "--threads", "1", "--no-progress"], repo_root)
    assert result.returncode == 0, result.stderr
    assert "skipped 1: 0002.jpg: image of 16000x16000 = 256 MP is above the limit of 50 MP (UNIFIED_NET_MAX_PIXELS); not decoded" in result.stdout + result.stderr
    assert [json.loads(line)["image_id"] for line in (tmp_path / "out.jsonl").read_text().splitlines()] == ["0001.jpg"]
    assert peak < PEAK_RSS_LIMIT, f"peak RSS {peak / 2**20:.0f} MiB"
    assert snapshot(frames) == before


def test_a_config_key_given_twice_is_an_error_naming_key_line_and_file(tmp_path):
    from unified_net.core.config import ConfigError, load_config

    path = tmp_path / "twice.yaml"
    path.write_text("tasks:\n  ball_goal: {}\ntrain:\n  lr: 1.0e-3\n  epochs: 2\n  lr: 5.0\n")
    with pytest.raises(ConfigError) as err:
        load_config(path)
    assert str(path) in str(err.value) and "key 'lr' is given twice in one mapping (first on line 4)" in str(err.value)


ABSURD = [("epochs", "true", "valid integer"), ("batch_size", "1000000000", "less than or equal to 4096"), ("threads", "100000", "less than or equal to 1024")]


@pytest.mark.parametrize(("key", "value", "problem"), ABSURD)
def test_absurd_train_values_are_refused_at_the_start(repo_root, key, value, problem):
    from unified_net.core.config import ConfigError, load_config

    with pytest.raises(ConfigError, match=f"train.{key}: .*{problem}"):
        load_config(repo_root / "configs" / "tiny.yaml", [f"train.{key}={value}"])


def test_a_torso21_alias_chain_is_refused_in_bounded_memory(tmp_path, repo_root):
    """678 bytes of nested aliases expand to 9^9 entries: refused before any is walked."""
    levels = ['a0: &a0 [x, x, x, x, x, x, x, x, x]'] + [f"a{i}: &a{i} [{', '.join([f'*a{i - 1}'] * 9)}]" for i in range(1, 10)]
    ann = tmp_path / "bomb.yaml"
    ann.write_text("\n".join(levels) + "\nimages: *a9\n")
    (tmp_path / "images").mkdir()
    before = snapshot(tmp_path)
    model = repo_root / "unified_net" / "weights" / "unified.safetensors"
    result, peak = run_limited(["eval", "--checkpoint", str(model), "--data", f"torso21:{ann}", "--images", str(tmp_path / "images"), "--no-progress"], repo_root)
    assert result.returncode != 0
    lines = [line for line in result.stderr.splitlines() if line.strip()]
    assert len(lines) == 1 and str(ann) in lines[0] and "expands to more than 5,000,000 nodes through its aliases" in lines[0], result.stderr
    assert peak < PEAK_RSS_LIMIT
    assert snapshot(tmp_path) == before
