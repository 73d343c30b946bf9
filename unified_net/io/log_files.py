"""Which reader reads a log: a path -> the LogReader of its storage (see log_reader).

In: a path (a .mcap file, a rosbag2 folder, a .db3 bag). Out: `is_log(path)` (by name, magic
bytes or metadata.yaml) and `open_log(path)`, the mcap_io or rosbag_io reader for it. Above
the readers, which import log_reader's interface, so that the dependency goes one way.
"""

from __future__ import annotations

import stat
from collections.abc import Sequence
from pathlib import Path

from unified_net.io.log_reader import LOG_SUFFIXES, MCAP_MAGIC, SQLITE_MAGIC, LogReader, LogReadError


def not_regular(path: Path) -> str | None:
    """Why an existing input that is neither a folder nor a regular file cannot be read (a FIFO
    or a device blocks or never ends: it is refused before it is opened), else None."""
    mode = path.stat().st_mode
    if stat.S_ISDIR(mode) or stat.S_ISREG(mode):
        return None
    kind = {stat.S_IFIFO: "a FIFO", stat.S_IFCHR: "a character device", stat.S_IFBLK: "a block device", stat.S_IFSOCK: "a socket"}.get(stat.S_IFMT(mode), "a special file")
    return f"{path}: is {kind}, not a regular file; give a log file, a folder, an image or a video"


def _magic(path: Path, n: int) -> bytes:
    with open(path, "rb") as f:
        return f.read(n)


def is_log(path: str | Path) -> bool:
    """Whether `path` looks like a log this module reads (by name, magic bytes or metadata.yaml)."""
    p = Path(path)
    if p.is_dir():
        return (p / "metadata.yaml").is_file()
    if p.suffix.lower() in LOG_SUFFIXES:
        return True
    head = _magic(p, 16) if p.is_file() else b""
    return head.startswith(MCAP_MAGIC) or head == SQLITE_MAGIC


def open_log(path: str | Path, topics: Sequence[str] | None = None, check: bool = True) -> LogReader:
    """The reader for a .mcap file, a rosbag2 folder or a .db3 file (see the module docstring).
    Raises FileNotFoundError, LogReadError (one line naming the file and the problem) or, with
    `check`, NoImageTopicError (when the topics are known up front)."""
    p = Path(path)
    if not p.exists():
        raise FileNotFoundError(f"{p}: no such file or folder")
    if not_regular(p):
        raise LogReadError(not_regular(p))
    # The readers are imported on use: the mcap, protobuf and rosbags libraries cost start-up
    # time to every command that only might read a log (image_sources is loaded by `infer`).
    if p.is_dir():
        from unified_net.io.rosbag_io import open_rosbag2_folder

        reader = open_rosbag2_folder(p, topics)
    elif p.suffix.lower() == ".db3" or _magic(p, len(SQLITE_MAGIC)) == SQLITE_MAGIC:
        from unified_net.io.rosbag_io import RosbagsReader

        reader = RosbagsReader(p, topics)
    else:
        from unified_net.io.mcap_io import McapImageReader

        reader = McapImageReader(p, topics, check=False)
    if check and reader.complete:
        reader.check_topics()
    return reader
