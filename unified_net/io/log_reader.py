"""One reader interface over robot logs: a single .mcap file, a rosbag2 folder (metadata.yaml
plus its storage files, mcap or sqlite3, split bags included) or a bare sqlite3 `.db3` bag.

In: a path and optionally the image topics wanted. Out: a `LogReader` that yields the image
messages (`ImageMessage`: topic, capture stamp and log time in integer ns, the still-encoded
payload) in log-time order, the CameraInfo / TF messages (`geometry()`), per-topic counts and
times (`topic_stats()`), and after iteration `skipped` (messages left out, by reason) and
`lost` (what a cut-off file lost, None when complete). MCAP storage is read with the mcap
library (mcap_io: it salvages cut-off files and reads Foxglove schemas too), sqlite3 storage
with the rosbags library (rosbag_io); log_files.open_log picks the reader for a path.
"""

from __future__ import annotations

import base64
from collections import Counter
from collections.abc import Collection, Iterator, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Callable, NamedTuple

ROS2_COMPRESSED_IMAGE = "sensor_msgs/msg/CompressedImage"
ROS2_IMAGE = "sensor_msgs/msg/Image"
FOXGLOVE_COMPRESSED_IMAGE = "foxglove.CompressedImage"
FOXGLOVE_RAW_IMAGE = "foxglove.RawImage"
IMAGE_SCHEMAS = (ROS2_COMPRESSED_IMAGE, ROS2_IMAGE, FOXGLOVE_COMPRESSED_IMAGE, FOXGLOVE_RAW_IMAGE)
CAMERA_INFO = "sensor_msgs/msg/CameraInfo"
TF_MESSAGE = "tf2_msgs/msg/TFMessage"
GEOMETRY_SCHEMAS = (CAMERA_INFO, TF_MESSAGE)
MCAP_MAGIC = b"\x89MCAP0\r\n"
SQLITE_MAGIC = b"SQLite format 3\x00"
LOG_SUFFIXES = (".mcap", ".db3")  # file names that are logs by name alone (lower case)
NS_PER_S = 1_000_000_000


def split_ns(stamp_ns: int) -> tuple[int, int]:
    """Integer ns -> (sec, nsec): whole seconds (rounded down) and the ns after them (0 <= nsec < 1e9)."""
    return int(stamp_ns // NS_PER_S), int(stamp_ns % NS_PER_S)


def join_ns(sec: Any, nsec: Any) -> int:
    """(sec, nsec) -> integer ns (the inverse of split_ns)."""
    return int(sec) * NS_PER_S + int(nsec)


LAYER_SUFFIXES = ("/segmentation",)  # image layers written beside a camera topic (io.mcap_results)

class LogReadError(ValueError):
    """The log cannot be read, or holds nothing this reader can use; the message names the file."""


class NoImageTopicError(LogReadError):
    """The log has no image topic (or not the one asked for); the message lists the topics
    found with their types."""


class NoDecoderError(Exception):
    """A channel's messages cannot be decoded (unknown encoding or schema dialect)."""


@dataclass(frozen=True)
class ImageMessage:
    """One camera message, still encoded. Compressed: `format` ("jpeg", "png",
    "bgr8; jpeg compressed bgr8") and the file bytes in `data`. Raw: `encoding` (rgb8,
    bgr8, mono8, bayer_*, yuv422, ...), width, height and `step` bytes per row.
    `frame_id`: the camera's TF frame from the header. `record` is the original (schema,
    channel, message) as mcap records, for copying it verbatim into an MCAP output."""

    topic: str
    schema_name: str
    stamp_ns: int
    log_time_ns: int
    data: bytes
    format: str = ""
    encoding: str = ""
    width: int = 0
    height: int = 0
    step: int = 0
    frame_id: str = ""
    record: tuple | None = None

    @property
    def compressed(self) -> bool:
        return self.schema_name in (ROS2_COMPRESSED_IMAGE, FOXGLOVE_COMPRESSED_IMAGE)


class LogRecord(NamedTuple):
    """One message of any topic, not yet decoded: decode() -> the message object (attribute
    or dict access), raising NoDecoderError or another exception for a bad message."""

    topic: str
    msgtype: str
    log_time_ns: int
    decode: Callable[[], Any]
    raw: tuple | None = None  # (schema, channel, message) as mcap records


MAX_RATE_HZ = 100_000.0  # a topic "faster" than this has log times that are not times


@dataclass
class TopicStats:
    """Messages of one topic: type, count, first and last log time (ns)."""

    msgtype: str
    count: int = 0
    first_ns: int | None = None
    last_ns: int | None = None

    @property
    def rate_hz(self) -> float | None:
        """Messages per second over the log times; None where they tell no rate: fewer than two
        messages, or log times all within a few microseconds (a recorder that wrote sequence
        numbers or zeros, not times: MAX_RATE_HZ is far above any sensor's)."""
        if self.count < 2 or self.first_ns is None or self.last_ns == self.first_ns:
            return None
        rate = (self.count - 1) / ((self.last_ns - self.first_ns) / 1e9)
        return None if rate > MAX_RATE_HZ else rate


def field(msg: Any, name: str) -> Any:
    return msg[name] if isinstance(msg, dict) else getattr(msg, name)


def header_stamp_ns(msg: Any) -> int:
    """A ROS message's header.stamp in integer ns."""
    t = field(field(msg, "header"), "stamp")
    return join_ns(field(t, "sec"), field(t, "nanosec"))


def _stamp_ns(msg: Any, schema_name: str) -> int:
    if schema_name.startswith("sensor_msgs/"):
        return header_stamp_ns(msg)
    t = field(msg, "timestamp")
    if isinstance(t, dict):  # Foxglove JSON: {"sec", "nsec"}
        return join_ns(t.get("sec", 0), t.get("nsec", 0))
    return join_ns(t.seconds, t.nanos)


def _frame_id(msg: Any, schema_name: str) -> str:
    if schema_name.startswith("sensor_msgs/"):
        return str(field(field(msg, "header"), "frame_id"))
    try:  # Foxglove images carry frame_id at the top level
        return str(field(msg, "frame_id"))
    except (KeyError, AttributeError):
        return ""


def _payload(msg: Any) -> bytes:
    data = field(msg, "data")
    # JSON carries bytes as base64 text (Foxglove's convention).
    return base64.b64decode(data) if isinstance(data, str) else bytes(data)


def image_message(schema_name: str, msg: Any, log_time_ns: int, topic: str, record=None) -> ImageMessage:
    """A decoded message of one of IMAGE_SCHEMAS -> ImageMessage. The capture stamp falls
    back to the log time when the camera left it at zero. Raises KeyError/AttributeError/
    ValueError on a malformed message."""
    stamp = _stamp_ns(msg, schema_name) or log_time_ns
    common = dict(topic=topic, schema_name=schema_name, stamp_ns=stamp, log_time_ns=log_time_ns, data=_payload(msg),
                  frame_id=_frame_id(msg, schema_name), record=record)
    if schema_name in (ROS2_COMPRESSED_IMAGE, FOXGLOVE_COMPRESSED_IMAGE):
        return ImageMessage(format=str(field(msg, "format")), **common)
    return ImageMessage(
        encoding=str(field(msg, "encoding")),
        width=int(field(msg, "width")),
        height=int(field(msg, "height")),
        step=int(field(msg, "step")),
        **common,
    )


def describe_topics(channels: dict[str, str]) -> str:
    return ", ".join(f"{t} ({s})" for t, s in sorted(channels.items())) or "none"


def camera_info_topic(image_topic: str, channels: dict[str, str]) -> str | None:
    """The CameraInfo topic that belongs to an image topic, by the ROS camera namespace
    convention (/ns/image_raw[/compressed] -> /ns/camera_info); the only CameraInfo topic
    when there is just one; else None."""
    infos = sorted(t for t, s in channels.items() if s == CAMERA_INFO)
    parts = [p for p in image_topic.split("/") if p]
    if parts and parts[-1] in ("compressed", "compressedDepth", "theora", "zstd"):
        parts = parts[:-1]  # image_transport suffix
    candidate = "/" + "/".join(parts[:-1] + ["camera_info"])
    if candidate in infos:
        return candidate
    return infos[0] if len(infos) == 1 else None


class LogReader:
    """Base of every log reader. Subclasses set `kind`, fill `channels` (topic -> type) and
    implement `_records(topics)`; `complete` says whether `channels` is known before reading
    (a cut-off MCAP file without summary learns its channels while it is read)."""

    kind = "log"

    def __init__(self, path: str | Path, topics: Sequence[str] | None = None):
        self.path = Path(path)
        self.requested = list(topics) if topics else None
        self.skipped: Counter[str] = Counter()
        self.geometry_skipped: Counter[str] = Counter()
        self.lost: str | None = None
        self.channels: dict[str, str] = {}
        self.complete = True

    def _records(self, topics: Collection[str] | None) -> Iterator[LogRecord]:
        """Messages of `topics` (None = every topic) in log-time order."""
        raise NotImplementedError

    def message_counts(self) -> dict[str, int] | None:
        """Topic -> message count where the log states it without being read (an MCAP summary's
        statistics, a bag's index); None where only a full pass would tell."""
        return None

    def image_topics(self) -> list[str]:
        """The image topics known so far (all of them once the channels are complete), without
        the image layers that `infer --mcap-out` writes beside a camera's topic."""
        return sorted(t for t, s in self.channels.items() if s in IMAGE_SCHEMAS and not self.is_layer(t))

    def is_layer(self, topic: str) -> bool:
        """Whether `topic` is an image layer of another image topic (TOPIC/segmentation): a
        picture of results, not a camera; read only when asked for by name."""
        return any(topic.endswith(s) and self.channels.get(topic[: -len(s)]) in IMAGE_SCHEMAS for s in LAYER_SUFFIXES)

    def check_topics(self) -> None:
        """Raise NoImageTopicError when there is no image topic, or a requested one is missing."""
        image_topics = self.image_topics()
        cut = f" (recording cut off: {self.lost})" if self.lost else ""
        if not image_topics:
            raise NoImageTopicError(f"{self.path}: no image topic; topics found: {describe_topics(self.channels)}{cut}")
        if self.requested:
            missing = [t for t in self.requested if t not in image_topics]
            if missing:
                raise NoImageTopicError(
                    f"{self.path}: no image topic {', '.join(missing)}; image topics: {', '.join(image_topics)}; "
                    f"all topics: {describe_topics(self.channels)}"
                )

    def _selection(self, types: Collection[str], wanted: Collection[str] | None) -> list[str] | None:
        """Topics to read for messages of `types` (None: not known up front, read all)."""
        if not self.complete:
            return None
        return [t for t, s in self.channels.items() if s in types and (wanted is None or t in wanted)]

    def __iter__(self) -> Iterator[ImageMessage]:
        topics = self._selection(IMAGE_SCHEMAS, self.requested)
        for rec in self._records(topics):
            if rec.msgtype not in IMAGE_SCHEMAS or (rec.topic not in self.requested if self.requested else self.is_layer(rec.topic)):
                continue
            try:
                yield image_message(rec.msgtype, rec.decode(), rec.log_time_ns, rec.topic, rec.raw)
            except NoDecoderError as e:
                self.skipped[f"no decoder for {rec.topic} ({e})"] += 1
            except Exception:  # one bad message (truncated CDR, wrong field types) must not end the run
                self.skipped[f"malformed {rec.msgtype} message"] += 1
        if not self.complete:
            self.check_topics()

    def geometry(self) -> Iterator[tuple[str, str, int, Any]]:
        """(topic, type, log time ns, decoded message) of every CameraInfo and TF message;
        undecodable ones are counted in `geometry_skipped`."""
        topics = self._selection(GEOMETRY_SCHEMAS, None)
        if topics == []:
            return
        for rec in self._records(topics):
            if rec.msgtype in GEOMETRY_SCHEMAS:
                try:
                    yield rec.topic, rec.msgtype, rec.log_time_ns, rec.decode()
                except Exception as e:
                    self.geometry_skipped[f"undecodable {rec.msgtype} on {rec.topic} ({type(e).__name__})"] += 1

    def topic_stats(self) -> dict[str, TopicStats]:
        """Per topic: type, message count, first and last log time (one pass, nothing decoded)."""
        stats = {t: TopicStats(s) for t, s in self.channels.items()}
        for rec in self._records(None):
            st = stats.setdefault(rec.topic, TopicStats(rec.msgtype))
            st.count += 1
            st.first_ns = rec.log_time_ns if st.first_ns is None else min(st.first_ns, rec.log_time_ns)
            st.last_ns = rec.log_time_ns if st.last_ns is None else max(st.last_ns, rec.log_time_ns)
        for t, s in self.channels.items():  # a stream reader learns channels while reading
            stats.setdefault(t, TopicStats(s)).msgtype = s
        return stats
