"""Image sources: an MCAP recording, an image folder and a video give the same SourceFrames
(real frames from ../shared/data/frames, MCAP and video files written here)."""

from __future__ import annotations

import shutil

import cv2
import numpy as np
import pytest

from unified_net.io.image_sources import DEFAULT_TOPIC, ImageSource, ImageSourceError
from unified_net.io.mcap_io import Ros2ImageWriter

T0 = 1_700_000_000_000_000_000
MS = 1_000_000


@pytest.fixture(scope="module")
def jpegs(shared_data):
    return [p.read_bytes() for p in sorted((shared_data / "frames").glob("*.jpg"))]


def test_folder_source(tmp_path, shared_data):
    frames = shared_data / "frames"
    for name in ("frame0256.jpg", "frame1563.jpg", "montreal-game02_aa_000001.png"):
        shutil.copy(frames / name, tmp_path / name)
    (tmp_path / "frame0999.jpg").write_bytes(b"\xff\xd8\xff not really a jpeg")
    (tmp_path / "notes.txt").write_text("not an image")
    got = list(ImageSource(tmp_path))
    assert [f.image_id for f in got] == ["frame0256.jpg", "frame0999.jpg", "frame1563.jpg", "montreal-game02_aa_000001.png"]
    assert all(f.topic == DEFAULT_TOPIC and f.stamp_ns is None for f in got)
    assert got[0].encoded == (frames / "frame0256.jpg").read_bytes() and got[0].media_type == "image/jpeg"
    assert got[3].media_type == "image/png" and got[3].image.shape == (600, 800, 3)
    assert got[1].image is None and "corrupt" in got[1].error
    assert [f.index for f in ImageSource(tmp_path, every=2)] == [0, 2]
    with pytest.raises(ImageSourceError, match="timed source"):
        ImageSource(tmp_path, start_s=1.0)
    empty = tmp_path / "empty"
    empty.mkdir()
    with pytest.raises(ImageSourceError, match="empty: no images"):
        ImageSource(empty)


def test_training_and_inference_list_the_same_image_files(tmp_path, shared_data):
    # One suffix list (image_limits.IMAGE_SUFFIXES) for an `images` training source and an
    # inference image folder: WebP and TIFF count for both, other files for neither.
    from unified_net.core.config import SourceConfig
    from unified_net.data.sources import load_source

    image = cv2.imread(str(shared_data / "frames" / "frame0256.jpg"))
    for name in ("a.jpg", "b.PNG", "c.webp", "d.tif", "e.tiff", "f.bmp"):
        assert cv2.imwrite(str(tmp_path / name), image)
    (tmp_path / "notes.txt").write_text("not an image")
    names = ["a.jpg", "b.PNG", "c.webp", "d.tif", "e.tiff", "f.bmp"]
    assert [f.image_id for f in ImageSource(tmp_path)] == names
    assert [s.image_id for s in load_source(SourceConfig(kind="images", path=str(tmp_path)), progress=False)] == names


def test_an_image_folder_plays_in_natural_order(tmp_path, shared_data):
    image = cv2.imread(str(shared_data / "frames" / "frame0256.jpg"))
    names = ["1.jpg", "2.jpg", "10.jpg", "10_x.jpg", "11.jpg", "frame2.jpg", "frame10.jpg"]
    for name in names:
        assert cv2.imwrite(str(tmp_path / name), image)
    assert [f.image_id for f in ImageSource(tmp_path)] == names  # not 1, 10, 10_x, 11, 2
    assert ImageSource(tmp_path, every=3).frame_total() == 3  # the progress total: 1, 10_x, frame10


def write_clip(path, shared_data, frames: int):
    """An MJPG .avi at 10 fps of a real frame (160x96) shifted 8 px per frame -> its path."""
    base = cv2.resize(cv2.imread(str(shared_data / "frames" / "frame0256.jpg")), (160, 96))
    writer = cv2.VideoWriter(str(path), cv2.VideoWriter_fourcc(*"MJPG"), 10.0, (160, 96))
    for i in range(frames):
        writer.write(np.roll(base, 8 * i, axis=1))
    writer.release()
    return path


def test_video_source_with_window_and_every(tmp_path, shared_data):
    path = write_clip(tmp_path / "clip.avi", shared_data, 10)
    got = list(ImageSource(path))
    assert len(got) == 10 and got[0].image.shape == (96, 160, 3)
    assert [f.stamp_ns for f in got[:3]] == [0, 100 * MS, 200 * MS]
    window = list(ImageSource(path, start_s=0.3, end_s=0.6))
    assert [f.index for f in window] == [3, 4, 5, 6]
    assert [f.index for f in ImageSource(path, every=4)] == [0, 4, 8]


def test_mcap_source_counts_corrupt_frames_and_applies_window(tmp_path, jpegs):
    path = tmp_path / "log.mcap"
    with Ros2ImageWriter(path) as w:
        for i in range(10):
            t = T0 + i * 100 * MS
            data = b"\xff\xd8\xff\xe0 broken" if i == 4 else jpegs[i % len(jpegs)]
            w.write_compressed("/a", t, data, log_time_ns=t + 3)
            w.write_compressed("/b", t + 50 * MS, jpegs[0], log_time_ns=t + 50 * MS + 3)
    frames = list(ImageSource(path, topics=["/a"]))
    assert [f.index for f in frames] == list(range(10))
    assert frames[4].image is None and frames[4].error == "corrupt jpeg image"
    assert frames[3].stamp_ns == T0 + 300 * MS and frames[3].log_time_ns == T0 + 300 * MS + 3
    assert frames[3].image_id == "/a#3"
    both = list(ImageSource(path, every=3, start_s=0.25, end_s=0.65))
    assert [(f.topic, f.index) for f in both] == [("/a", 3), ("/b", 3), ("/a", 6), ("/b", 6)]


def test_cut_off_mcap_is_noted(tmp_path, jpegs):
    path = tmp_path / "log.mcap"
    with Ros2ImageWriter(path, chunk_size=150_000) as w:
        for i in range(8):
            w.write_compressed("/cam", T0 + i * 33 * MS, jpegs[i % len(jpegs)])
    data = path.read_bytes()
    path.write_bytes(data[: len(data) // 2])
    source = ImageSource(path)
    got = list(source)
    assert 2 <= len(got) < 8 and all(f.image is not None for f in got)
    assert len(source.notes) == 1 and "recording cut off" in source.notes[0]


def test_unsupported_input(tmp_path):
    path = tmp_path / "table.csv"
    path.write_text("a,b\n")
    with pytest.raises(ImageSourceError, match="table.csv: not an MCAP file, a rosbag2 folder or .db3 bag, an image folder or a video"):
        ImageSource(path)
    with pytest.raises(FileNotFoundError, match="nothing.mcap"):
        ImageSource(tmp_path / "nothing.mcap")


def test_video_frames_carry_their_position_not_a_1970_capture_time(tmp_path, shared_data, tiny_ckpt):
    """A video's stamps are positions in the file (from 0): the JSON lines give stamp_ns but no
    capture_time, where a log's frames carry their capture date."""
    import json

    from unified_net.cli.main import main

    path = write_clip(tmp_path / "clip.avi", shared_data, 3)
    assert not any(f.wall_clock for f in ImageSource(path))
    out = tmp_path / "clip.jsonl"
    assert main(["infer", str(path), "--model", str(tiny_ckpt), "--jsonl", str(out), "--threads", "1", "--no-progress"]) == 0
    lines = [json.loads(line) for line in out.read_text().splitlines()]
    assert [line["stamp_ns"] for line in lines] == [0, 100 * MS, 200 * MS] and not any("capture_time" in line for line in lines)
