"""The output guard of every command (issue 32, item 1): an output is never, and never replaces,
a file an input consists of (the files inside an input folder or bag included, through links),
nor a FIFO, device or socket; --overwrite replaces only a regular file or a folder / recording
this project wrote; a second run to the same output fails at its start naming the first one's
PID; a killed run's temporaries are cleared by the next run to that output.

Each case builds its situation in a temporary folder, runs the real command as a subprocess and
checks the exit code, the one-line error naming the path, and that every file that existed
before is byte-identical after."""

from __future__ import annotations

import os
import signal
import socket
import stat
import subprocess
import sys
import time
from pathlib import Path

import cv2
import numpy as np
import pytest
from rosbags.rosbag2 import StoragePlugin
from test_bags import write_bag

from unified_net.core.outputs import lock_outputs, lock_path, stale_temps
from unified_net.io.mcap_io import Ros2ImageWriter

REPO = Path(__file__).resolve().parents[1]


ENV = {**os.environ, "OMP_NUM_THREADS": "1", "PYTHONPATH": os.pathsep.join([str(REPO), os.environ.get("PYTHONPATH", "")])}  # this checkout first


def cli(*args, timeout: float = 240) -> subprocess.CompletedProcess:
    """`python -m unified_net ARGS`, run to its end."""
    return subprocess.run([sys.executable, "-m", "unified_net", *map(str, args)], cwd=REPO, env=ENV, capture_output=True, text=True, timeout=timeout)


def start(*args) -> subprocess.Popen:
    """`python -m unified_net ARGS`, started in the background."""
    return subprocess.Popen([sys.executable, "-m", "unified_net", *map(str, args)], cwd=REPO, env=ENV, stdout=subprocess.PIPE, stderr=subprocess.PIPE)


def snapshot(folder: Path) -> dict[str, object]:
    """Every entry under `folder`: a regular file's bytes, else its kind (a FIFO is never read)."""
    out = {}
    for p in sorted(folder.rglob("*")):
        mode = p.lstat().st_mode
        out[str(p.relative_to(folder))] = p.read_bytes() if stat.S_ISREG(mode) else stat.S_IFMT(mode)
    return out


def refused(result: subprocess.CompletedProcess, path: Path, problem: str) -> None:
    """Exit code 2 and one error line naming `path` and the problem."""
    lines = [line for line in result.stderr.splitlines() if line.strip()]
    assert result.returncode == 2, result.stderr
    assert len(lines) == 1 and "Traceback" not in result.stderr, result.stderr
    assert str(path) in lines[0] and problem in lines[0], lines[0]


def jpeg(value: int = 90) -> bytes:
    return cv2.imencode(".jpg", np.full((48, 64, 3), value, np.uint8))[1].tobytes()


@pytest.fixture()
def images(tmp_path) -> Path:
    folder = tmp_path / "images"
    folder.mkdir()
    for i in range(2):
        (folder / f"frame{i:04d}.jpg").write_bytes(jpeg(60 + 40 * i))
    return folder


# ----------------------------------------------------------------------------- inside an input


@pytest.mark.parametrize(
    ("plugin", "flag", "victim"),
    [
        (StoragePlugin.SQLITE3, "--jsonl", "bag.db3"),
        (StoragePlugin.SQLITE3, "--jsonl", "metadata.yaml"),
        (StoragePlugin.MCAP, "--mcap-out", "bag.mcap"),
    ],
)
def test_infer_never_writes_a_file_of_its_input_bag(tmp_path, plugin, flag, victim):
    bag = write_bag(tmp_path / "bag", plugin, [jpeg(), jpeg(120)])
    assert (bag / victim).is_file()
    before = snapshot(tmp_path)
    refused(cli("infer", bag, flag, bag / victim, "--overwrite", "--no-progress"), bag / victim, f"is inside the input folder {bag}")
    # Given its storage file, the bag is still the whole folder: its metadata.yaml is part of it.
    storage = next(p for p in bag.iterdir() if p.name != "metadata.yaml")
    refused(cli("infer", storage, "--jsonl", bag / "metadata.yaml", "--overwrite", "--no-progress"), bag / "metadata.yaml", f"is inside the input folder {bag}")
    assert snapshot(tmp_path) == before


def test_infer_never_writes_an_input_image_through_links(tmp_path, images):
    frame = images / "frame0001.jpg"
    (tmp_path / "linked").symlink_to(images)
    os.link(frame, tmp_path / "hard.jpg")
    (tmp_path / "soft.jpg").symlink_to(frame)
    before = snapshot(tmp_path)
    refused(cli("infer", images, "--jsonl", frame, "--overwrite", "--no-progress"), frame, f"is inside the input folder {images}")
    via = tmp_path / "linked" / "frame0001.jpg"
    refused(cli("infer", images, "--jsonl", via, "--overwrite", "--no-progress"), via, f"is inside the input folder {images}")
    # Outside the folder, but the same file as one of its images.
    refused(cli("infer", images, "--jsonl", tmp_path / "hard.jpg", "--overwrite", "--no-progress"), tmp_path / "hard.jpg", f"is the file {frame} of the input {images}")
    refused(cli("infer", images, "--jsonl", tmp_path / "soft.jpg", "--overwrite", "--no-progress"), tmp_path / "soft.jpg", f"is inside the input folder {images}")
    refused(cli("infer", images / "frame0000.jpg", "--jsonl", tmp_path, "--overwrite", "--no-progress"), tmp_path, "is a folder holding the input")
    assert snapshot(tmp_path) == before


def test_eval_never_writes_over_its_labels(tmp_path):
    ann = tmp_path / "coco" / "ann.json"
    ann.parent.mkdir()
    ann.write_text('{"images": [], "annotations": [], "categories": []}\n')
    (ann.parent / "images").mkdir()
    (ann.parent / "images" / "0001.jpg").write_bytes(jpeg())
    voc = tmp_path / "voc"
    voc.mkdir()
    (voc / "00001.xml").write_text("<annotation><filename>00001.jpg</filename></annotation>\n")
    before = snapshot(tmp_path)
    refused(cli("eval", "--data", f"coco_keypoints:{ann}", "--json", ann, "--overwrite", "--no-progress"), ann, f"is the input {ann}")
    image = ann.parent / "images" / "0001.jpg"  # images/ beside the JSON is read too
    refused(cli("eval", "--data", f"coco_keypoints:{ann}", "--json", image, "--overwrite", "--no-progress"), image, "is inside the input folder")
    refused(cli("eval", "--data", f"voc:{voc}", "--json", voc / "00001.xml", "--overwrite", "--no-progress"), voc / "00001.xml", f"is inside the input folder {voc}")
    assert snapshot(tmp_path) == before


def test_bench_json_is_guarded_and_replaces_only_with_overwrite(tmp_path):
    config = tmp_path / "tiny.yaml"
    config.write_bytes((REPO / "configs" / "tiny.yaml").read_bytes())
    old = tmp_path / "old.json"
    old.write_text("[]\n")
    before = snapshot(tmp_path)
    refused(cli("bench", "--config", config, "--json", config, "--overwrite"), config, f"is the input {config}")
    refused(cli("bench", "--config", config, "--log", old, "--json", old, "--overwrite"), old, f"is the input {old}")
    refused(cli("bench", "--config", config, "--json", old), old, "already exists (pass --overwrite to replace it)")
    assert snapshot(tmp_path) == before


# ----------------------------------------------------------------------------- not a regular file


def make_special(path: Path, kind: str) -> socket.socket | None:
    """A FIFO, a character device (the null device's numbers, made in the test folder) or a
    listening socket at `path`; returns the socket to keep it open."""
    if kind == "fifo":
        os.mkfifo(path)
    elif kind == "device":
        try:
            os.mknod(path, stat.S_IFCHR | 0o666, os.makedev(1, 3))
        except PermissionError:
            pytest.skip("creating a character device needs root (CAP_MKNOD)")
    else:
        sock = socket.socket(socket.AF_UNIX)
        sock.bind(str(path))
        return sock
    return None


@pytest.mark.parametrize(("kind", "name"), [("fifo", "FIFO"), ("device", "character device"), ("socket", "socket")])
def test_a_special_file_is_never_an_output(tmp_path, images, kind, name):
    target = tmp_path / "out.jsonl"
    sock = make_special(target, kind)
    (tmp_path / "link.jsonl").symlink_to(target)
    before = snapshot(tmp_path)
    try:
        for out in (target, tmp_path / "link.jsonl"):
            for extra in ([], ["--overwrite"]):
                refused(cli("infer", images, "--jsonl", out, "--no-progress", *extra, timeout=60), out, f"is a {name}, not a regular file")
    finally:
        if sock is not None:
            sock.close()
    assert snapshot(tmp_path) == before


@pytest.mark.parametrize("command", ["eval", "export", "tune", "bench", "synth"])
def test_every_command_refuses_a_fifo_output(tmp_path, command):
    fifo = tmp_path / ("out.pt" if command == "tune" else "out.onnx")  # tune refuses an .onnx name first
    os.mkfifo(fifo)
    model = REPO / "unified_net" / "weights" / "unified.safetensors"
    args = {
        "eval": ["eval", "--json", fifo, "--overwrite"],
        "export": ["export", "--out", fifo, "--overwrite"],
        "tune": ["tune", "--checkpoint", model, "--out", fifo, "--overwrite"],
        "bench": ["bench", "--config", "configs/tiny.yaml", "--json", fifo, "--overwrite"],
        "synth": ["synth", "--match", fifo, "--seconds", "1", "--overwrite"],
    }[command]
    refused(cli(*args, timeout=120), fifo, "is a FIFO, not a regular file")
    assert snapshot(tmp_path) == {fifo.name: stat.S_IFIFO}


# ----------------------------------------------------------------------------- only what we wrote


def test_synth_overwrite_wipes_only_a_complete_synth_dataset(tmp_path):
    coco = tmp_path / "my_coco"  # a user's COCO set: annotations.json, images, a README; no COMPLETE
    (coco / "images").mkdir(parents=True)
    (coco / "annotations.json").write_text('{"images": [], "annotations": [], "categories": []}\n')
    (coco / "images" / "000001.jpg").write_bytes(jpeg())
    (coco / "README").write_text("twenty hand-labelled images\n")
    ds = tmp_path / "ds"
    small = ["--count", "1", "--width", "64", "--height", "48", "--no-progress"]
    assert cli("synth", "--out", ds, *small).returncode == 0
    (ds / "COMPLETE").unlink()  # as a dataset whose writing or copy was cut short
    before = snapshot(tmp_path)
    for folder in (coco, ds):
        refused(cli("synth", "--out", folder, *small, "--overwrite"), folder, "not a dataset written by `unified-net synth` (no COMPLETE)")
    assert snapshot(tmp_path) == before


def test_synth_match_overwrite_replaces_only_its_own_recording(tmp_path):
    bags = [write_bag(tmp_path / "sq", StoragePlugin.SQLITE3, [jpeg()]) / "sq.db3", write_bag(tmp_path / "mc", StoragePlugin.MCAP, [jpeg()]) / "mc.mcap"]
    plain = tmp_path / "robot.mcap"  # an MCAP as another recorder writes it
    with Ros2ImageWriter(plain) as w:
        w.write_compressed("/camera/image_raw/compressed", 1_700_000_000_000_000_000, jpeg(), frame_id="camera")
    before = snapshot(tmp_path)
    match = ["--seconds", "0.2", "--fps", "5", "--width", "64", "--height", "48", "--no-progress", "--overwrite"]
    for recording in [*bags, plain]:
        refused(cli("synth", "--match", recording, *match), recording, "not a recording written by `unified-net synth --match`")
    assert snapshot(tmp_path) == before
    ours = tmp_path / "ours.mcap"
    assert cli("synth", "--match", ours, *match).returncode == 0
    first = ours.read_bytes()
    assert cli("synth", "--match", ours, *match, "--seed", "3").returncode == 0  # its own recording: replaced
    assert ours.read_bytes() != first


# ----------------------------------------------------------------------------- concurrent and killed runs


def test_a_second_run_to_a_locked_output_fails_naming_the_pid(tmp_path, images):
    out = tmp_path / "out.jsonl"
    with lock_outputs({"--jsonl": out}):
        before = snapshot(tmp_path)
        refused(cli("infer", images, "--jsonl", out, "--no-progress"), out, f"another run (PID {os.getpid()}) is writing it")
        assert snapshot(tmp_path) == before
    assert not lock_path(out).exists()
    run = tmp_path / "run"
    with lock_outputs({"--out": run}):  # train locks its run folder
        refused(cli("train", "--config", "configs/tiny.yaml", "--out", run, "--no-progress"), run, f"another run (PID {os.getpid()}) is writing it")
    assert sorted(p.name for p in tmp_path.iterdir()) == ["images"]  # no run folder, no lock file


def test_two_concurrent_synth_runs_the_second_fails_at_start(tmp_path):
    ds = tmp_path / "ds"
    first = start("synth", "--out", ds, "--count", "100000", "--width", "64", "--height", "48", "--no-progress")
    try:
        deadline = time.time() + 120
        while not any(tmp_path.glob(".ds.*.tmp/images/000001.jpg")):
            assert first.poll() is None and time.time() < deadline, first.communicate()[1].decode()
            time.sleep(0.05)
        second = cli("synth", "--out", ds, "--count", "1", "--width", "64", "--height", "48", "--no-progress", "--overwrite")
        refused(second, ds, f"another run (PID {first.pid}) is writing it")
    finally:
        first.send_signal(signal.SIGTERM)
        first.communicate(timeout=120)
    assert list(tmp_path.iterdir()) == []  # the first run's staging folder and lock file are gone


def test_a_killed_runs_temporaries_are_cleared_by_the_next_run(tmp_path):
    out = tmp_path / "match.mcap"
    killed = start("synth", "--match", out, "--seconds", "10000", "--fps", "10", "--width", "64", "--height", "48", "--no-progress")
    deadline = time.time() + 120
    while not any(p.stat().st_size > 0 for p in tmp_path.glob(".match.*.tmp.mcap")):
        assert killed.poll() is None and time.time() < deadline, killed.communicate()[1].decode()
        time.sleep(0.05)
    killed.kill()  # SIGKILL: no handler runs, the temporary and the lock file stay
    killed.communicate(timeout=60)
    assert stale_temps(tmp_path) and lock_path(out).exists()
    result = cli("synth", "--match", out, "--seconds", "0.2", "--fps", "5", "--width", "64", "--height", "48", "--no-progress")
    assert result.returncode == 0, result.stderr
    assert sorted(p.name for p in tmp_path.iterdir()) == ["match.mcap"]


def test_the_default_data_of_a_checkpoint_and_yolo_list_files_are_inputs_too(tmp_path):
    """Without --data, eval and tune read the checkpoint config's data.val and export --int8 its
    data.train: those files are inputs as much as given ones; so are the images and labels a
    YOLO list file names, wherever they lie."""
    import yaml

    from unified_net.core.config import load_config
    from unified_net.model.checkpoint import save_checkpoint
    from unified_net.model.network import UnifiedNet

    voc = tmp_path / "voc"
    voc.mkdir()
    (voc / "00001.jpg").write_bytes(jpeg())
    (voc / "00001.xml").write_text("<annotation><filename>00001.jpg</filename></annotation>\n")
    yolo_images, yolo_labels = tmp_path / "elsewhere" / "images", tmp_path / "elsewhere" / "labels"
    yolo_images.mkdir(parents=True)
    yolo_labels.mkdir()
    (yolo_images / "0001.jpg").write_bytes(jpeg())
    (yolo_labels / "0001.txt").write_text("0 0.5 0.5 0.2 0.2\n")
    listing = tmp_path / "yolo" / "train.txt"
    listing.parent.mkdir()
    listing.write_text(f"{yolo_images / '0001.jpg'}\n")
    (listing.parent / "obj.names").write_text("ball\n")
    config = yaml.safe_load((REPO / "configs" / "tiny.yaml").read_text())
    config["data"]["val"] = [{"kind": "voc", "path": str(voc)}]
    config["data"]["train"] = [{"kind": "yolo", "path": str(listing)}]
    (tmp_path / "cfg.yaml").write_text(yaml.safe_dump(config))
    cfg = load_config(tmp_path / "cfg.yaml")
    checkpoint = tmp_path / "model.pt"
    save_checkpoint(checkpoint, UnifiedNet(cfg).eval(), cfg)
    before = snapshot(tmp_path)
    label = voc / "00001.xml"
    refused(cli("eval", "--checkpoint", checkpoint, "--json", label, "--overwrite", "--no-progress"), label, f"is inside the input folder {voc}")
    refused(cli("tune", "--checkpoint", checkpoint, "--out", voc / "tuned.pt", "--no-progress"), voc / "tuned.pt", f"is inside the input folder {voc}")
    out = yolo_images / "model.onnx"
    refused(cli("export", "--checkpoint", checkpoint, "--int8", "--out", out, "--no-progress"), out, f"is inside the input folder {yolo_images}")
    label = yolo_labels / "0001.txt"
    refused(cli("eval", "--checkpoint", checkpoint, "--data", f"yolo:{listing}", "--json", label, "--overwrite", "--no-progress"), label, f"is inside the input folder {yolo_labels}")
    assert snapshot(tmp_path) == before


def test_a_run_that_fails_leaves_no_empty_output_folders(tmp_path):
    voc = tmp_path / "voc"
    voc.mkdir()
    (voc / "00001.xml").write_text("<annotation><filename>00001.jpg</filename></annotation>\n")  # no labelled class: a data error
    (voc / "00001.jpg").write_bytes(jpeg())
    out = tmp_path / "new" / "metrics" / "m.json"
    result = cli("eval", "--data", f"voc:{voc}", "--json", out, "--no-progress")
    assert result.returncode == 2 and "no labelled classes" in result.stderr, result.stderr
    assert not (tmp_path / "new").exists()
    (tmp_path / "kept").mkdir()
    result = cli("eval", "--data", f"voc:{voc}", "--json", tmp_path / "kept" / "new" / "m.json", "--no-progress")
    assert result.returncode == 2 and sorted(p.name for p in tmp_path.iterdir()) == ["kept", "voc"] and (tmp_path / "kept").is_dir()
