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


def coco_with_crowd(tmp_path: Path, segmentation) -> Path:
    """A COCO keypoint file of one real 64x48 image whose one crowd region is `segmentation`."""
    (tmp_path / "images").mkdir(exist_ok=True)
    cv2.imwrite(str(tmp_path / "images" / "a.jpg"), np.full((48, 64, 3), 90, np.uint8))
    ann = tmp_path / "ann.json"
    ann.write_text(json.dumps({
        "images": [{"id": 1, "file_name": "a.jpg", "width": 64, "height": 48}],
        "annotations": [{"id": 1, "image_id": 1, "iscrowd": 1, "category_id": 1, "num_keypoints": 0, "keypoints": [0] * 18, "segmentation": segmentation}],
        "categories": [{"id": 1, "name": "robot", "keypoints": ["head", "trunk", "left_hand", "right_hand", "left_foot", "right_foot"]}],
    }))
    return ann


@pytest.mark.parametrize("segmentation, problem", [
    ({"size": [60000, 60000], "counts": [0, 60000 * 60000]}, "crowd RLE size [60000, 60000] differs from the image 48x64"),
    ([[0, 0, 1e308, 0, 1e308, 1e308]], "crowd polygon coordinates beyond 4x the image's 64x48"),
], ids=["uncompressed-rle-60000", "polygon-1e308"])
def test_a_crowd_region_larger_than_its_image_is_a_bad_record_in_bounded_memory(tmp_path, repo_root, segmentation, problem):
    """pycocotools allocates an RLE's own size and rasterises polygons point by point: 3.4 GB,
    or a segfault, from a 200-byte annotation unless the sizes are checked first."""
    ann = coco_with_crowd(tmp_path, segmentation)
    before = snapshot(tmp_path)
    model = repo_root / "unified_net" / "weights" / "unified.safetensors"
    result, peak = run_limited(["eval", "--checkpoint", str(model), "--data", f"coco_keypoints:{ann}", "--no-progress"], repo_root)
    assert result.returncode == 2, result.stderr  # a data error, not a crash (a segfault is -11)
    assert "Traceback" not in result.stderr and str(ann) in result.stderr and problem in result.stderr, result.stderr
    assert peak < PEAK_RSS_LIMIT, f"peak RSS {peak / 2**20:.0f} MiB"
    assert snapshot(tmp_path) == before


def zstd_bomb_mcap(path: Path, raw_bytes: int) -> None:
    """An MCAP (no summary, as a recorder that was killed leaves it) of one real JPEG frame,
    then a sensor_msgs/Image of `raw_bytes` zero bytes in one zstd chunk of a few KB."""
    import zlib

    import zstandard
    from mcap.data_stream import RecordBuilder
    from mcap.records import Channel, Chunk, DataEnd, Footer, Header, Message, Schema
    from mcap.writer import MCAP0_MAGIC

    from unified_net.io.mcap_io import _message, _typestore, ros2_msgdef

    ts, out = _typestore(), RecordBuilder()
    Header(profile="ros2", library="test").write(out)
    for i, name in enumerate(("sensor_msgs/msg/CompressedImage", "sensor_msgs/msg/Image"), start=1):
        Schema(id=i, name=name, encoding="ros2msg", data=ros2_msgdef(name).encode()).write(out)
        Channel(id=i, topic=f"/camera{i}", message_encoding="cdr", schema_id=i, metadata={}).write(out)
    header = {"stamp": {"sec": 1, "nanosec": 0}, "frame_id": "camera"}
    jpeg = cv2.imencode(".jpg", np.full((48, 64, 3), 90, np.uint8))[1].tobytes()
    small = bytes(ts.serialize_cdr(_message("sensor_msgs/msg/CompressedImage", {"header": header, "format": "jpeg", "data": jpeg}), "sensor_msgs/msg/CompressedImage"))
    inner = RecordBuilder()
    Message(channel_id=1, sequence=0, log_time=10**9, publish_time=10**9, data=small).write(inner)
    inner = inner.end()
    Chunk(message_start_time=10**9, message_end_time=10**9, uncompressed_size=len(inner), uncompressed_crc=zlib.crc32(inner), compression="", data=inner).write(out)
    width = 4096
    image = {"header": header, "height": raw_bytes // (3 * width), "width": width, "encoding": "rgb8", "is_bigendian": 0, "step": 3 * width, "data": b""}
    cdr = bytearray(ts.serialize_cdr(_message("sensor_msgs/msg/Image", image), "sensor_msgs/msg/Image"))
    cdr[-4:] = struct.pack("<I", raw_bytes)  # the data field's length; its zero bytes are streamed into the compressor
    message = RecordBuilder()
    Message(channel_id=2, sequence=1, log_time=2 * 10**9, publish_time=2 * 10**9, data=bytes(cdr)).write(message)
    record = bytearray(message.end())
    record[1:9] = struct.pack("<Q", len(record) - 9 + raw_bytes)
    compressor = zstandard.ZstdCompressor(level=1).compressobj(size=len(record) + raw_bytes)
    parts, zeros = [compressor.compress(bytes(record))], bytes(64 << 20)
    for _ in range(raw_bytes // len(zeros)):
        parts.append(compressor.compress(zeros))
    parts.append(compressor.flush())
    Chunk(message_start_time=2 * 10**9, message_end_time=2 * 10**9, uncompressed_size=len(record) + raw_bytes, uncompressed_crc=0, compression="zstd", data=b"".join(parts)).write(out)
    DataEnd(data_section_crc=0).write(out)
    Footer(summary_start=0, summary_offset_start=0, summary_crc=0).write(out)
    path.write_bytes(MCAP0_MAGIC + out.end() + MCAP0_MAGIC)


def test_a_zstd_chunk_that_expands_to_1_gb_is_refused_before_it_is_decompressed(tmp_path, repo_root):
    bag = tmp_path / "bomb.mcap"
    zstd_bomb_mcap(bag, 1 << 30)
    assert bag.stat().st_size < 200_000
    before = snapshot(tmp_path)
    out = tmp_path / "out.jsonl"
    result, peak = run_limited(["infer", str(bag), "--jsonl", str(out), "--threads", "1", "--no-progress"], repo_root)
    assert result.returncode == 0 and "Traceback" not in result.stderr, result.stderr
    assert "declares 1024 MiB uncompressed, above the limit of 256 MiB; its messages are lost" in result.stderr, result.stderr
    assert [json.loads(line)["stamp_ns"] for line in out.read_text().splitlines()] == [10**9]  # the frame before it is read
    assert peak < PEAK_RSS_LIMIT, f"peak RSS {peak / 2**20:.0f} MiB"
    assert {k: v for k, v in snapshot(tmp_path).items() if k != "out.jsonl"} == before


def test_a_raw_image_above_the_pixel_limit_is_skipped(tmp_path, repo_root):
    """64 MP of mono8 (64 MB, under the chunk limit): skipped by the pixel limit, as an encoded one is."""
    from unified_net.io.mcap_io import Ros2ImageWriter

    bag = tmp_path / "raw.mcap"
    with Ros2ImageWriter(bag) as w:
        w.write_compressed("/camera", 10**9, cv2.imencode(".jpg", np.full((48, 64, 3), 90, np.uint8))[1].tobytes())
        w.write_raw("/camera_raw", 2 * 10**9, np.zeros((8000, 8000), np.uint8), "mono8")
    before = snapshot(tmp_path)
    out = tmp_path / "out.jsonl"
    result, peak = run_limited(["infer", str(bag), "--jsonl", str(out), "--threads", "1", "--no-progress"], repo_root)
    assert result.returncode == 0 and "Traceback" not in result.stderr, result.stderr
    assert "image of 8000x8000 = 64 MP is above the limit of 50 MP" in result.stdout + result.stderr, result.stdout + result.stderr
    assert len(out.read_text().splitlines()) == 1
    assert peak < PEAK_RSS_LIMIT, f"peak RSS {peak / 2**20:.0f} MiB"
    assert {k: v for k, v in snapshot(tmp_path).items() if k != "out.jsonl"} == before


def tiff_declaring(width: int, height: int) -> bytes:
    """A real 64x48 deflate TIFF whose ImageWidth / ImageLength tags say width x height."""
    import io

    from PIL import Image

    buf = io.BytesIO()
    Image.fromarray(np.full((48, 64, 3), 90, np.uint8)).save(buf, format="TIFF", compression="tiff_adobe_deflate")
    data = bytearray(buf.getvalue())
    assert data[:4] == b"II*\0"
    ifd = struct.unpack_from("<I", data, 4)[0]
    for i in range(struct.unpack_from("<H", data, ifd)[0]):
        entry = ifd + 2 + 12 * i
        tag, kind = struct.unpack_from("<HH", data, entry)
        if tag in (256, 257):  # ImageWidth, ImageLength: SHORT or LONG
            struct.pack_into("<H" if kind == 3 else "<I", data, entry + 8, width if tag == 256 else height)
    return bytes(data)


def test_infer_skips_a_deflate_tiff_declaring_256_mp_in_bounded_memory(tmp_path, repo_root):
    frames = tmp_path / "frames"
    frames.mkdir()
    cv2.imwrite(str(frames / "0001.jpg"), np.full((480, 640, 3), 90, np.uint8))
    (frames / "0002.tif").write_bytes(tiff_declaring(16000, 16000))
    assert image_limits.image_size((frames / "0002.tif").read_bytes()) == (16000, 16000)
    before = snapshot(frames)
    result, peak = run_limited(["infer", str(frames), "--jsonl", str(tmp_path / "out.jsonl"), "--threads", "1", "--no-progress"], repo_root)
    assert result.returncode == 0, result.stderr
    assert "skipped 1: 0002.tif: image of 16000x16000 = 256 MP is above the limit of 50 MP" in result.stdout + result.stderr
    assert peak < PEAK_RSS_LIMIT, f"peak RSS {peak / 2**20:.0f} MiB"
    assert snapshot(frames) == before
