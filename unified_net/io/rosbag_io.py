"""rosbag2 logs: a bag folder (metadata.yaml + storage files) or a bare sqlite3 `.db3` file.

In: a path and optionally the image topics wanted. Out: a LogReader (see log_reader). The
folder's metadata.yaml names the storage and its files in order (split bags): uncompressed
MCAP storage is read file by file with the mcap reader (mcap_io, which salvages a cut-off
file); sqlite3 storage and compressed bags with the rosbags library, which also decodes the
CDR messages. A sqlite3 database cannot be read past a cut, so a cut-off .db3 is an error.
"""

from __future__ import annotations

from collections.abc import Collection, Iterator, Sequence
from contextlib import contextmanager
from pathlib import Path, PurePath

import yaml
from mcap.records import Channel, Message, Schema

from unified_net.io.log_reader import LOG_SUFFIXES, SQLITE_MAGIC, LogReader, LogReadError, LogRecord
from unified_net.io.mcap_io import ROS2_SCHEMAS, McapImageReader, ros2_msgdef


def _typestore():
    from rosbags.typesys import Stores, get_typestore

    # Bags written by ROS 2 before Iron carry no message definitions: decode with Humble's.
    return get_typestore(Stores.ROS2_HUMBLE)


def _reason(err: Exception, path: Path) -> str:
    """A rosbags/sqlite error message without the path it repeats."""
    return str(err).replace(f" {path}", "").replace(f"'{path}'", "the file").strip()


class RosbagsReader(LogReader):
    """A rosbag2 bag read with rosbags' AnyReader: a folder (sqlite3 storage, or compressed)
    or a bare .db3 file."""

    def __init__(self, path: str | Path, topics: Sequence[str] | None = None, kind: str = "sqlite3 bag file"):
        super().__init__(path, topics)
        self.kind = kind
        if self.path.is_file():
            with open(self.path, "rb") as f:
                head = f.read(len(SQLITE_MAGIC))
            if not head:
                raise LogReadError(f"{self.path}: empty file (0 bytes), not a sqlite3 bag")
            if head != SQLITE_MAGIC:
                raise LogReadError(f"{self.path}: not a sqlite3 database (it starts with {head[:8]!r}), so not a .db3 bag")
        self._store = _typestore()
        with self._open() as reader:
            self.channels = {c.topic: c.msgtype for c in reader.connections}
            self._counts: dict[str, int] = {}
            for c in reader.connections:  # the bag's own index: no message read
                self._counts[c.topic] = self._counts.get(c.topic, 0) + c.msgcount

    def message_counts(self) -> dict[str, int] | None:
        return dict(self._counts)

    @contextmanager
    def _open(self):
        from rosbags.highlevel import AnyReader

        reader = AnyReader([self.path], default_typestore=self._store)
        try:
            reader.open()
        except Exception as e:  # AnyReaderError, sqlite errors, YAML errors: all mean "not readable"
            reason = _reason(e, self.path)
            if "missing tables" in reason:
                reason = "a sqlite3 database without the rosbag2 tables (topics, messages): not a bag"
            elif "malformed" in reason:
                reason = f"corrupt or cut-off sqlite3 database ({reason}); sqlite cannot read a truncated database"
            raise LogReadError(f"{self.path}: cannot read this {self.kind}: {reason}") from None
        try:
            yield reader
        finally:
            reader.close()

    def _records(self, topics: Collection[str] | None) -> Iterator[LogRecord]:
        if topics is not None and not topics:
            return
        with self._open() as reader:
            connections = [c for c in reader.connections if topics is None or c.topic in topics]
            try:
                for con, log_time, raw in reader.messages(connections=connections):
                    yield LogRecord(con.topic, con.msgtype, int(log_time), lambda raw=raw, t=con.msgtype: reader.deserialize(raw, t), self._raw(con, log_time, raw))
            except Exception as e:  # a page that sqlite cannot read: keep what came before it
                self.lost = f"unreadable after the messages read ({type(e).__name__}: {_reason(e, self.path)})"

    def _raw(self, con, log_time: int, raw: bytes) -> tuple | None:
        """The message as mcap records (schema text of this project) for verbatim copies of images."""
        if con.msgtype not in ROS2_SCHEMAS:
            return None
        schema = Schema(id=1 + ROS2_SCHEMAS.index(con.msgtype), name=con.msgtype, encoding="ros2msg", data=ros2_msgdef(con.msgtype).encode())
        return schema, Channel(id=con.id, topic=con.topic, message_encoding="cdr", schema_id=schema.id, metadata={}), Message(con.id, int(log_time), bytes(raw), int(log_time), 0)


class McapFolderReader(LogReader):
    """A rosbag2 folder with MCAP storage: its files in metadata order, each read with the mcap
    reader (so a cut-off last file is salvaged as a single .mcap is)."""

    def __init__(self, path: Path, files: list[Path], topics: Sequence[str] | None = None):
        super().__init__(path, topics)
        self.kind = f"rosbag2 folder (mcap storage, {len(files)} file{'s' * (len(files) != 1)})"
        self.parts = [McapImageReader(f, topics, check=False) for f in files]
        self.complete = all(p.complete for p in self.parts)
        for p in self.parts:
            self.channels.update(p.channels)

    def message_counts(self) -> dict[str, int] | None:
        parts = [p.message_counts() for p in self.parts]
        if any(c is None for c in parts):
            return None
        counts: dict[str, int] = {}
        for part in parts:
            for topic, n in part.items():
                counts[topic] = counts.get(topic, 0) + n
        return counts

    def _records(self, topics: Collection[str] | None) -> Iterator[LogRecord]:
        lost = []
        try:
            for part in self.parts:
                yield from part._records(topics)
                self.channels.update(part.channels)
                self.skipped.update(part.skipped)
                part.skipped.clear()
                if part.lost:
                    lost.append(f"{part.path.name}: {part.lost}")
        finally:
            self.lost = "; ".join(lost) or None


def open_rosbag2_folder(path: Path, topics: Sequence[str] | None = None) -> LogReader:
    """A rosbag2 folder -> its reader. Raises LogReadError naming the folder or file and the
    problem (no or unreadable metadata.yaml, unknown storage, storage files missing)."""
    meta = path / "metadata.yaml"
    if not meta.is_file():
        found = sorted(p.name for p in path.iterdir() if p.suffix.lower() in LOG_SUFFIXES)
        hint = f"; it holds {', '.join(found)}: pass that file instead" if found else ""
        raise LogReadError(f"{path}: not a rosbag2 folder (no metadata.yaml){hint}")
    try:
        info = yaml.safe_load(meta.read_text())["rosbag2_bagfile_information"]
        storage = info["storage_identifier"]
        files = [path / PurePath(f).name for f in info["relative_file_paths"]]
    except yaml.YAMLError as e:
        mark = getattr(e, "problem_mark", None)
        where = f" at line {mark.line + 1}, column {mark.column + 1}" if mark is not None else ""
        raise LogReadError(f"{meta}: not a rosbag2 metadata file (YAML error{where}: {getattr(e, 'problem', None) or type(e).__name__})") from None
    except (KeyError, TypeError, UnicodeDecodeError) as e:
        raise LogReadError(f"{meta}: not a rosbag2 metadata file ({type(e).__name__}: {e})") from None
    missing = [f.name for f in files if not f.is_file()]
    if missing:
        raise LogReadError(f"{meta}: names storage files that are missing: {', '.join(missing)}")
    if not files:
        raise LogReadError(f"{meta}: names no storage files")
    compressed = str(info.get("compression_mode") or "").lower() not in ("", "none")
    if storage == "mcap" and not compressed:
        return McapFolderReader(path, files, topics)
    if storage not in ("mcap", "sqlite3"):
        raise LogReadError(f"{meta}: storage {storage!r} is not supported (mcap or sqlite3)")
    return RosbagsReader(path, topics, kind=f"rosbag2 folder ({storage} storage{', compressed' if compressed else ''}, {len(files)} file{'s' * (len(files) != 1)})")

