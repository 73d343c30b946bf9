"""Robot logs as teams record them: rosbag2 folders (MCAP and sqlite3 storage, split bags) and
bare .db3 files written by the rosbags library exactly as `ros2 bag record` lays them out, real
JPEG frames, read back through the one reader interface; broken files of every kind give one
clear line naming the file, exit code 2 and no output."""

from __future__ import annotations

import json
import shutil
import sqlite3

import numpy as np
import pytest
import yaml
from mcap.reader import make_reader
from mcap_ros2.decoder import DecoderFactory as Ros2DecoderFactory
from rosbags.rosbag2 import StoragePlugin, Writer
from rosbags.typesys import Stores, get_typestore

from unified_net.cli import main as cli
from unified_net.io.image_sources import ImageSource
from unified_net.io.log_files import open_log
from unified_net.io.log_reader import LogReadError, NoImageTopicError
from unified_net.io.mcap_io import Ros2ImageWriter

T0 = 1_700_000_000_000_000_000
MS = 1_000_000
CAM = "/camera/image_raw/compressed"
STORE = get_typestore(Stores.ROS2_HUMBLE)


@pytest.fixture(scope="module")
def jpegs(shared_data):
    return [p.read_bytes() for p in sorted((shared_data / "frames").glob("*.jpg"))]


def write_bag(path, plugin, frames, start=0):
    """A rosbag2 folder with `frames` JPEGs on CAM (frame i stamped T0 + i * 100 ms, logged
    2 ms later) and a std_msgs/String topic beside it."""
    ci, hdr, tm = (STORE.types[t] for t in ("sensor_msgs/msg/CompressedImage", "std_msgs/msg/Header", "builtin_interfaces/msg/Time"))
    string = STORE.types["std_msgs/msg/String"]
    with Writer(path, version=8, storage_plugin=plugin) as w:
        cam = w.add_connection(CAM, ci.__msgtype__, typestore=STORE)
        chat = w.add_connection("/chatter", string.__msgtype__, typestore=STORE)
        for i, data in enumerate(frames, start):
            t = T0 + i * 100 * MS
            msg = ci(header=hdr(stamp=tm(sec=t // 10**9, nanosec=t % 10**9), frame_id="camera_optical_frame"), format="jpeg", data=np.frombuffer(data, np.uint8))
            w.write(cam, t + 2 * MS, STORE.serialize_cdr(msg, ci.__msgtype__))
            w.write(chat, t + 3 * MS, STORE.serialize_cdr(string(data=f"frame {i}"), string.__msgtype__))
    return path


@pytest.fixture(scope="module")
def bags(tmp_path_factory, jpegs):
    """The same 6 frames as a single .mcap, a rosbag2 MCAP folder split in two files, a sqlite3
    folder and its bare .db3 file."""
    root = tmp_path_factory.mktemp("bags")
    frames = [jpegs[i % len(jpegs)] for i in range(6)]
    single = root / "single.mcap"
    with Ros2ImageWriter(single, chunk_size=100_000) as w:  # about one frame per chunk
        for i, data in enumerate(frames):
            t = T0 + i * 100 * MS
            w.write_compressed(CAM, t, data, frame_id="camera_optical_frame", log_time_ns=t + 2 * MS)
    # A split bag as ros2 bag writes it: NAME_0.mcap, NAME_1.mcap and one metadata.yaml naming both.
    a = write_bag(root / "a", StoragePlugin.MCAP, frames[:3])
    b = write_bag(root / "b", StoragePlugin.MCAP, frames[3:], start=3)
    split = root / "split"
    split.mkdir()
    shutil.copy(a / "a.mcap", split / "split_0.mcap")
    shutil.copy(b / "b.mcap", split / "split_1.mcap")
    meta = yaml.safe_load((a / "metadata.yaml").read_text())
    info = meta["rosbag2_bagfile_information"]
    info["relative_file_paths"] = ["split_0.mcap", "split_1.mcap"]
    info["message_count"] = 12
    (split / "metadata.yaml").write_text(yaml.safe_dump(meta))
    sqlite = write_bag(root / "sq", StoragePlugin.SQLITE3, frames)
    return {"frames": frames, "mcap": single, "split": split, "sqlite": sqlite, "db3": sqlite / "sq.db3"}


@pytest.mark.parametrize("kind", ["mcap", "split", "sqlite", "db3"])
def test_every_kind_gives_the_same_frames(bags, kind):
    source = ImageSource(bags[kind])
    assert source.topics == [CAM]
    got = list(source)
    assert [f.image_id for f in got] == [f"{CAM}#{i}" for i in range(6)]
    assert [f.stamp_ns for f in got] == [T0 + i * 100 * MS for i in range(6)]
    assert [f.log_time_ns for f in got] == [T0 + i * 100 * MS + 2 * MS for i in range(6)]
    assert [f.encoded for f in got] == bags["frames"]
    assert all(f.image is not None and f.message.frame_id == "camera_optical_frame" for f in got)
    assert not source.skipped and not source.notes


def test_reader_kinds_and_topic_choice(bags):
    assert open_log(bags["mcap"]).kind == "MCAP file"
    assert open_log(bags["split"]).kind == "rosbag2 folder (mcap storage, 2 files)"
    assert open_log(bags["sqlite"]).kind == "rosbag2 folder (sqlite3 storage, 1 file)"
    assert open_log(bags["db3"]).kind == "sqlite3 bag file"
    for kind in ("split", "db3"):
        reader = open_log(bags[kind])
        assert reader.channels == {CAM: "sensor_msgs/msg/CompressedImage", "/chatter": "std_msgs/msg/String"}
        with pytest.raises(NoImageTopicError, match=r"no image topic /front; image topics: /camera/image_raw/compressed; all topics: /camera"):
            open_log(bags[kind], topics=["/front"])
    window = list(ImageSource(bags["db3"], every=2, start_s=0.15))
    assert [f.index for f in window] == [2, 4]


def test_infer_on_a_sqlite_bag_writes_results_and_copies_images(bags, tiny_ckpt, tmp_path, capsys):
    out = tmp_path / "out"
    code = cli.main(["infer", str(bags["sqlite"]), "--model", str(tiny_ckpt), "--jsonl", str(out / "r.jsonl"), "--mcap-out", str(out / "r.mcap"), "--no-progress"])
    assert code == 0, capsys.readouterr().err
    lines = [json.loads(line) for line in (out / "r.jsonl").read_text().splitlines()]
    assert [(d["topic"], d["frame"], d["stamp_ns"]) for d in lines] == [(CAM, i, T0 + i * 100 * MS) for i in range(6)]
    # The image messages are the bag's own CDR bytes, under a ROS 2 schema the mcap tools decode.
    db = sqlite3.connect(bags["db3"])
    original = [bytes(r[0]) for r in db.execute("SELECT data FROM messages JOIN topics ON topics.id = topic_id WHERE name = ? ORDER BY timestamp", (CAM,))]
    db.close()
    with open(out / "r.mcap", "rb") as f:
        copied = [(s.name, m.data, bytes(d.data)) for s, c, m, d in make_reader(f, decoder_factories=[Ros2DecoderFactory()]).iter_decoded_messages(topics=[CAM])]
    assert [n for n, _, _ in copied] == ["sensor_msgs/msg/CompressedImage"] * 6
    assert [m for _, m, _ in copied] == original
    assert [d for _, _, d in copied] == bags["frames"]


def test_cut_off_split_bag_keeps_the_complete_part(bags, tmp_path):
    folder = tmp_path / "cut"
    shutil.copytree(bags["split"], folder)
    last = folder / "split_1.mcap"
    last.write_bytes(last.read_bytes()[: last.stat().st_size // 2])
    source = ImageSource(folder)
    got = list(source)
    assert 3 <= len(got) < 6 and [f.encoded for f in got] == bags["frames"][: len(got)]
    assert len(source.notes) == 1 and "split_1.mcap" in source.notes[0] and "bytes" in source.notes[0]


def _cuts(size: int) -> list[int]:
    """Every byte of the head and the tail (magic, header, summary, footer) and 40 cuts between."""
    return sorted(set(range(0, min(size, 80))) | set(range(max(0, size - 60), size)) | set(np.linspace(0, size, 40, dtype=int).tolist()))


@pytest.mark.parametrize("kind", ["mcap", "split_0"])
def test_mcap_cut_at_any_byte_is_salvaged_or_one_clear_error(bags, tmp_path, kind):
    src = bags["mcap"] if kind == "mcap" else bags["split"] / "split_0.mcap"
    data = src.read_bytes()
    full = [m.data for m in open_log(src)]
    path = tmp_path / "cut.mcap"
    outcomes = set()
    for cut in _cuts(len(data)):
        path.write_bytes(data[:cut])
        try:
            reader = open_log(path)
            got = [m.data for m in reader]
        except LogReadError as e:  # NoImageTopicError included
            assert str(path) in str(e) and "\n" not in str(e), (cut, str(e))
            outcomes.add("error")
            continue
        assert got == full[: len(got)], cut
        assert reader.lost is not None or cut == len(data), cut
        outcomes.add("salvaged" if len(got) < len(full) else "complete")
    assert outcomes >= ({"error", "salvaged"} if kind == "mcap" else {"error"})


def test_db3_cut_is_one_clear_error_or_a_prefix(bags, tmp_path):
    data = bags["db3"].read_bytes()
    path = tmp_path / "cut.db3"
    for cut in np.linspace(0, len(data) - 1, 12, dtype=int).tolist():
        path.write_bytes(data[:cut])
        try:
            got = [m.data for m in open_log(path)]
        except LogReadError as e:
            assert str(path) in str(e) and "\n" not in str(e), (cut, str(e))
            continue
        assert got == bags["frames"][: len(got)], cut


def _broken_inputs(root, bags):
    """name -> (path, words the error must contain)."""
    cases = {}
    (root / "empty.mcap").write_bytes(b"")
    cases["empty mcap"] = (root / "empty.mcap", "empty file")
    (root / "five.mcap").write_bytes(b"\x89MCAP")
    cases["5-byte mcap"] = (root / "five.mcap", "only 5 bytes")
    (root / "text.mcap").write_bytes(b"hello, this is a text file\n")
    cases["wrong magic"] = (root / "text.mcap", "not an MCAP file")
    (root / "empty.db3").write_bytes(b"")
    cases["empty db3"] = (root / "empty.db3", "empty file")
    (root / "garbage.db3").write_bytes(b"not a database at all" * 50)
    cases["garbage db3"] = (root / "garbage.db3", "not a sqlite3 database")
    db = sqlite3.connect(root / "other.db3")
    db.execute("CREATE TABLE scores (team TEXT, goals INTEGER)")
    db.commit()
    db.close()
    cases["sqlite, not a bag"] = (root / "other.db3", "not a bag")
    data = bags["db3"].read_bytes()
    (root / "cut.db3").write_bytes(data[: len(data) // 2])
    cases["cut db3"] = (root / "cut.db3", "cut-off")
    missing = root / "missing"
    shutil.copytree(bags["split"], missing)
    (missing / "split_1.mcap").unlink()
    cases["metadata names a missing file"] = (missing, "split_1.mcap")
    badyaml = root / "badyaml"
    badyaml.mkdir()
    (badyaml / "metadata.yaml").write_text("rosbag2_bagfile_information: [unclosed\n")
    cases["bad metadata.yaml"] = (badyaml, "not a rosbag2 metadata file")
    loose = root / "loose"
    loose.mkdir()
    shutil.copy(bags["mcap"], loose / "x.mcap")
    cases["mcap folder without metadata"] = (loose, "x.mcap")
    return cases


def test_broken_inputs_give_one_line_exit_2_and_no_output(bags, tiny_ckpt, tmp_path, capsys):
    cases = _broken_inputs(tmp_path, bags)
    for name, (path, words) in cases.items():
        out = tmp_path / "out" / name.replace(" ", "_")
        code = cli.main(["infer", str(path), "--model", str(tiny_ckpt), "--jsonl", str(out / "r.jsonl"), "--rrd", str(out / "r.rrd"), "--no-progress"])
        err = capsys.readouterr().err.strip()
        assert code == 2, (name, err)
        assert err.startswith("error: ") and "\n" not in err and "Traceback" not in err, (name, err)
        assert str(path) in err and words in err, (name, err)
        assert not out.exists() or not list(out.iterdir()), name
