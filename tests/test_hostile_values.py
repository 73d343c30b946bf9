"""Hostile inputs and values (issue 32 items 3 and 4): each case builds its file in a temporary
folder, runs the real command in a subprocess and checks the one error line naming the file or
flag and the problem, the exit code, and that every file that existed before is byte-identical
after. FIFOs, a zstd-corrupt MCAP chunk, JSON nested 5000 deep, RLE counts past uint32, absurd
thread counts and sizes, geometry flags, flags of the other mode, out-of-range labels."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import cv2
import numpy as np
import pytest
from test_hostile_inputs import snapshot

LOG = Path(__file__).resolve().parents[1] / "logs" / "sample_match.mcap"


def cli(args: list[str], cwd: Path, timeout: float = 300) -> subprocess.CompletedProcess:
    env = {**os.environ, "OMP_NUM_THREADS": "1"}
    return subprocess.run([sys.executable, "-m", "unified_net", *args], cwd=cwd, env=env, capture_output=True, text=True, timeout=timeout)


def error_line(result: subprocess.CompletedProcess) -> str:
    """Exit 2, no traceback, exactly one line that says error -> that line."""
    assert result.returncode == 2, (result.returncode, result.stderr)
    assert "Traceback" not in result.stderr, result.stderr
    errors = [line for line in result.stderr.splitlines() if "error:" in line]
    assert len(errors) == 1, result.stderr
    return errors[0]


# ---------------------------------------------------------------------------------------
# item 3: FIFOs, corrupt chunks, nesting, overflow, absurd counts and sizes


@pytest.mark.parametrize("command", [["info"], ["infer", "--jsonl", "out.jsonl", "--threads", "1", "--no-progress"]])
def test_a_fifo_named_mcap_is_refused_at_once(tmp_path, repo_root, command):
    fifo = tmp_path / "stream.mcap"
    os.mkfifo(fifo)
    result = cli([command[0], str(fifo), *[str(tmp_path / a) if a.endswith(".jsonl") else a for a in command[1:]]], repo_root, timeout=60)
    assert f"{fifo}: is a FIFO, not a regular file" in error_line(result)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["stream.mcap"]


def corrupt_chunk_copy(dst: Path, which: int = 1) -> int:
    """A copy of the sample log with 64 bytes flipped in the middle of chunk `which`'s
    compressed data -> that chunk's offset."""
    from mcap.reader import SeekingReader

    data = bytearray(LOG.read_bytes())
    with open(LOG, "rb") as f:
        chunks = sorted(SeekingReader(f).get_summary().chunk_indexes, key=lambda c: c.chunk_start_offset)
    chunk = chunks[which]
    assert chunk.compression == "zstd" and len(chunks) > which + 1
    middle = chunk.chunk_start_offset + chunk.chunk_length // 2
    data[middle : middle + 64] = bytes(b ^ 0xFF for b in data[middle : middle + 64])
    dst.write_bytes(bytes(data))
    return chunk.chunk_start_offset


def test_info_salvages_the_chunks_around_a_zstd_corrupt_one(tmp_path, repo_root):
    bad = tmp_path / "bad.mcap"
    offset = corrupt_chunk_copy(bad)
    before = snapshot(tmp_path)
    result = cli(["info", str(bad), "--json"], repo_root)
    assert result.returncode == 0 and "Traceback" not in result.stderr, result.stderr
    whole = json.loads(cli(["info", str(LOG), "--json"], repo_root).stdout)
    salvaged = json.loads(result.stdout)
    assert f"the chunk at byte {offset} is unreadable (ZstdError); its messages are lost" in salvaged["lost"]
    counts = {t: r["count"] for t, r in salvaged["topics"].items()}
    assert 0 < counts["/camera/image_raw/compressed"] < whole["topics"]["/camera/image_raw/compressed"]["count"]
    assert salvaged["end_ns"] == whole["end_ns"]  # the chunks after the damaged one are read too
    assert snapshot(tmp_path) == before


def test_infer_runs_on_past_a_zstd_corrupt_chunk(tmp_path, repo_root, tiny_ckpt):
    bad = tmp_path / "bad.mcap"
    offset = corrupt_chunk_copy(bad)
    before = snapshot(tmp_path)
    out = tmp_path / "out.jsonl"
    result = cli(["infer", str(bad), "--model", str(tiny_ckpt), "--every", "10", "--jsonl", str(out), "--threads", "1", "--no-progress"], repo_root)
    assert result.returncode == 0 and "Traceback" not in result.stderr, result.stderr
    assert f"the chunk at byte {offset} is unreadable (ZstdError)" in result.stderr
    stamps = [json.loads(line)["stamp_ns"] for line in out.read_text().splitlines()]
    assert 0 < len(stamps) < 9 and stamps == sorted(stamps)
    assert {k: v for k, v in snapshot(tmp_path).items() if k != "out.jsonl"} == before


def coco_file(tmp_path: Path, images: list[dict], annotations: list[dict]) -> Path:
    (tmp_path / "images").mkdir(exist_ok=True)
    for im in images:
        cv2.imwrite(str(tmp_path / "images" / im["file_name"]), np.full((im["height"], im["width"], 3), 90, np.uint8))
    ann = tmp_path / "ann.json"
    ann.write_text(json.dumps({"images": images, "annotations": annotations, "categories": [{"id": 1, "name": "robot", "keypoints": KEYPOINTS}]}))
    return ann


KEYPOINTS = ["head", "trunk", "left_hand", "right_hand", "left_foot", "right_foot"]


def eval_coco(ann: Path, repo_root: Path, *extra: str) -> subprocess.CompletedProcess:
    model = repo_root / "unified_net" / "weights" / "unified.safetensors"
    return cli(["eval", "--checkpoint", str(model), "--data", f"coco_keypoints:{ann}", "--threads", "1", "--no-progress", *extra], repo_root)


def test_json_nested_5000_deep_is_one_line(tmp_path, repo_root):
    (tmp_path / "images").mkdir()
    ann = tmp_path / "ann.json"
    ann.write_text("[" * 5000 + "]" * 5000)
    before = snapshot(tmp_path)
    assert f"{ann}: not valid JSON (nested too deeply)" in error_line(eval_coco(ann, repo_root))
    assert snapshot(tmp_path) == before


def pose(visibility: int = 2) -> list[float]:
    return [v for i in range(6) for v in (10.0 + 5 * i, 10.0 + 5 * i, visibility)]


def test_rle_counts_past_uint32_are_a_bad_record_not_an_overflow(tmp_path, repo_root):
    crowd = {"id": 2, "image_id": 1, "category_id": 1, "iscrowd": 1, "keypoints": [0] * 18, "segmentation": {"size": [48, 64], "counts": [2**40, 3072]}}
    ann = coco_file(tmp_path, [{"id": 1, "file_name": "a.jpg", "width": 64, "height": 48}], [crowd])
    before = snapshot(tmp_path)
    result = eval_coco(ann, repo_root)
    line = error_line(result)
    assert "1 of 1 samples are bad" in line, line
    assert f"{ann} image a.jpg: unreadable or missing crowd segmentation (OverflowError" in result.stderr
    assert snapshot(tmp_path) == before


ABSURD_FLAGS = [
    (["infer", str(LOG), "--threads", "100000"], "argument --threads: must be in 1..1024 threads, got 100000"),
    (["eval", "--threads", "100000"], "argument --threads: must be in 1..1024 threads, got 100000"),
    (["tune", "--checkpoint", "x.pt", "--out", "y.pt", "--threads", "100000"], "argument --threads: must be in 1..1024 threads, got 100000"),
    (["eval", "--short-side", "100000"], "argument --short-side: must be in 1..4096 pixels, got 100000"),
    (["export", "--out", "x.onnx", "--height", "100000"], "argument --height: must be in 1..4096 pixels, got 100000"),
    (["bench", "--config", "configs/tiny.yaml", "--sizes", "100000x100000", "--no-int8", "--synth", "0"], "--sizes '100000x100000': width and height must be at most 4096 pixels"),
    (["bench", "--config", "configs/tiny.yaml", "--threads", "1,100000", "--no-int8", "--synth", "0"], "--threads '1,100000': thread counts must lie in 1..1024"),
    (["bench", "--warmup", "-1"], "argument --warmup: must be at least 0, got -1"),
    (["bench", "--synth", "-1"], "argument --synth: must be at least 0, got -1"),
    (["bench", "--config", "configs/tiny.yaml", "--log", "no/such.mcap"], "--log no/such.mcap: no such file"),
    (["infer", str(LOG), "--ball-radius", "-1"], "argument --ball-radius: must be a finite number > 0, got -1"),
    (["infer", str(LOG), "--ball-radius", "nan"], "argument --ball-radius: must be a finite number > 0, got nan"),
    (["infer", str(LOG), "--ball-radius", "inf"], "argument --ball-radius: must be a finite number > 0, got inf"),
    (["infer", str(LOG), "--max-distance", "-5"], "argument --max-distance: must be a finite number > 0, got -5"),
    (["infer", str(LOG), "--max-distance", "nan"], "argument --max-distance: must be a finite number > 0, got nan"),
    (["infer", str(LOG), "--max-distance", "0"], "argument --max-distance: must be a finite number > 0, got 0"),
    (["tune", "--checkpoint", "unified_net/weights/unified.safetensors", "--out", "tuned.onnx"], "--out tuned.onnx: tune writes a checkpoint, so the name must end in .pt or .safetensors"),
    (["synth", "--out", "ds", "--count", "2", "--seconds", "3"], "--seconds belongs to --match"),
    (["synth", "--out", "ds", "--count", "2", "--no-masks"], "--no-masks belongs to --match"),
    (["synth", "--out", "ds", "--count", "2", "--fps", "5", "--no-masks"], "--fps, --no-masks belong to --match"),
    (["train", "--config", "configs/tiny.yaml", "--set", "train.threads=100000"], "train.threads: Input should be less than or equal to 1024"),
]


@pytest.mark.parametrize(("args", "message"), ABSURD_FLAGS, ids=[" ".join(a[:1] + a[-2:]) for a, _ in ABSURD_FLAGS])
def test_absurd_values_are_refused_in_one_line_before_any_work(tmp_path, repo_root, args, message):
    cwd = tmp_path / "cwd"
    cwd.mkdir()
    (cwd / "configs").symlink_to(repo_root / "configs")
    (cwd / "unified_net").symlink_to(repo_root / "unified_net")
    before = snapshot(tmp_path)
    result = cli([a if not a.startswith("configs/") else str(repo_root / a) for a in args], cwd, timeout=120)
    assert message in error_line(result)
    assert snapshot(tmp_path) == before and sorted(p.name for p in cwd.iterdir()) == ["configs", "unified_net"]


def test_bench_reads_its_checkpoint_before_it_exports_the_baseline(tmp_path, repo_root):
    result = cli(["bench", "--config", str(repo_root / "configs" / "tiny.yaml"), "--checkpoint", str(tmp_path / "no.pt"), "--no-int8"], tmp_path, timeout=120)
    assert f"{tmp_path / 'no.pt'}: checkpoint not found" in error_line(result)
    assert "exported" not in result.stdout  # no half-minute baseline export before the refusal


# ---------------------------------------------------------------------------------------
# item 4: values that name nothing, labels out of range


def test_init_fresh_prefix_that_names_no_tensor_is_an_error_naming_it(tmp_path, repo_root, tiny_ckpt):
    run = tmp_path / "run"
    result = cli(["train", "--config", "configs/tiny.yaml", "--out", str(run), "--no-progress", "--set", "train.threads=1", "--set", f"train.init={tiny_ckpt}",
                  "--set", "train.init_fresh=[heads.ball_goal, haeds.robot_pose]"], repo_root)
    line = error_line(result)
    assert "train.init_fresh: 'haeds.robot_pose' is the start of no tensor name of this model" in line and "'heads.ball_goal'" not in line, line
    assert not (run / "last.pt").exists()


def voc_folder(tmp_path: Path, boxes: list[tuple[str, list[float]]]) -> Path:
    folder = tmp_path / "voc"
    folder.mkdir()
    for i, (cls, box) in enumerate(boxes):
        cv2.imwrite(str(folder / f"{i:05d}.jpg"), np.full((48, 64, 3), 90, np.uint8))
        coords = "".join(f"<{k}>{v:g}</{k}>" for k, v in zip(("xmin", "ymin", "xmax", "ymax"), box))
        (folder / f"{i:05d}.xml").write_text(f"<annotation><object><name>{cls}</name><bndbox>{coords}</bndbox></object></annotation>")
    return folder


def test_a_voc_box_of_1e308_is_a_bad_record_named_against_max_bad_fraction(tmp_path, repo_root):
    folder = voc_folder(tmp_path, [("ball", [0, 0, 1e308, 1e308])] + [("ball", [10, 10, 20, 20])] * 3)
    before = snapshot(tmp_path)
    model = repo_root / "unified_net" / "weights" / "unified.safetensors"
    result = cli(["eval", "--checkpoint", str(model), "--data", f"voc:{folder}", "--threads", "1", "--no-progress"], repo_root)
    assert result.returncode == 2 and "Traceback" not in result.stderr, result.stderr
    assert "1 of 4 samples are bad (more than max_bad_fraction=0.05)" in result.stderr
    assert f"{folder / '00000.xml'}: box [0.0, 0.0, 1e+308, 1e+308] reaches more than the image's own size beyond the 64x48 image" in result.stderr
    assert snapshot(tmp_path) == before


def test_keypoint_visibility_9_is_a_bad_record(tmp_path, repo_root):
    images = [{"id": i, "file_name": f"{i}.jpg", "width": 64, "height": 48} for i in (1, 2)]
    anns = [{"id": 10, "image_id": 1, "category_id": 1, "keypoints": pose(9)}, {"id": 11, "image_id": 2, "category_id": 1, "keypoints": pose(2)}]
    ann = coco_file(tmp_path, images, anns)
    before = snapshot(tmp_path)
    result = eval_coco(ann, repo_root)
    assert result.returncode == 2 and "1 of 2 samples are bad" in result.stderr, result.stderr
    assert f"{ann} image 1.jpg: annotation 10 has keypoint visibility 9, not 0, 1 or 2" in result.stderr
    assert snapshot(tmp_path) == before


def test_duplicate_coco_image_ids_are_bad_records_naming_both_files(tmp_path, repo_root):
    images = [{"id": 1, "file_name": "a.jpg", "width": 64, "height": 48}, {"id": 1, "file_name": "b.jpg", "width": 64, "height": 48},
              {"id": 2, "file_name": "c.jpg", "width": 64, "height": 48}]
    ann = coco_file(tmp_path, images, [{"id": 10, "image_id": 1, "category_id": 1, "keypoints": pose()}, {"id": 11, "image_id": 2, "category_id": 1, "keypoints": pose()}])
    before = snapshot(tmp_path)
    result = eval_coco(ann, repo_root)
    assert result.returncode == 2 and "2 of 3 samples are bad" in result.stderr, result.stderr
    assert f"{ann}: image id 1 is given to 2 images (a.jpg, b.jpg)" in result.stderr
    assert snapshot(tmp_path) == before


# ---------------------------------------------------------------------------------------
# item 5: camera geometry from a log cut off before its summary


def test_a_log_cut_off_before_its_footer_keeps_its_camera_geometry(tmp_path, repo_root, tiny_ckpt):
    cut = tmp_path / "cut.mcap"
    cut.write_bytes(LOG.read_bytes()[:-2000])  # the summary and footer gone, every chunk whole
    before = snapshot(tmp_path)
    listed = json.loads(cli(["info", str(cut), "--json"], repo_root).stdout)
    assert listed["lost"] and listed["topics"]["/camera/camera_info"]["count"] == 90
    rows = {}
    for name, log in (("cut", cut), ("whole", LOG)):
        out = tmp_path / f"{name}.jsonl"
        result = cli(["infer", str(log), "--model", str(tiny_ckpt), "--every", "30", "--jsonl", str(out), "--threads", "1", "--no-progress"], repo_root)
        assert result.returncode == 0 and "pixels only" not in result.stderr, result.stderr
        rows[name] = [json.loads(line) for line in out.read_text().splitlines()]
    assert [r["ground_frame"] for r in rows["cut"]] == ["map"] * 3
    assert rows["cut"] == rows["whole"]
    assert {k: v for k, v in snapshot(tmp_path).items() if not k.endswith(".jsonl")} == before
