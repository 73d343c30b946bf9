"""Read camera images out of MCAP recordings and write MCAP files (images as a robot
records them, results as `foxglove.ImageAnnotations`).

Reading: an MCAP path -> `ImageMessage`s (topic, capture stamp and log time in integer
nanoseconds since the epoch, the still-encoded image payload) in log-time order, from
ROS 2 `sensor_msgs/msg/CompressedImage` / `Image` and `foxglove.CompressedImage` /
`RawImage` (protobuf or JSON). Writing: image bytes (JPEG/PNG) or (h, w[, c]) uint8
arrays -> an MCAP file any MCAP tool (Foxglove, rerun, ros2 bag) reads.
"""

from __future__ import annotations

import base64
import json
import logging
from collections import Counter
from collections.abc import Iterator, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Callable

import numpy as np
from foxglove_schemas_protobuf.CompressedImage_pb2 import CompressedImage as PbCompressedImage
from foxglove_schemas_protobuf.RawImage_pb2 import RawImage as PbRawImage
from google.protobuf.timestamp_pb2 import Timestamp
from mcap.decoder import DecoderFactory
from mcap.exceptions import InvalidMagic
from mcap.reader import SeekingReader
from mcap.records import Channel, Message, Schema
from mcap.stream_reader import StreamReader
from mcap.writer import Writer
from mcap_protobuf.decoder import DecoderFactory as ProtobufDecoderFactory
from mcap_protobuf.schema import build_file_descriptor_set
from mcap_ros2._dynamic import serialize_dynamic
from mcap_ros2.decoder import DecoderFactory as Ros2DecoderFactory

log = logging.getLogger(__name__)

# ROS 2 message definitions as rosbag2 stores them: the message's own fields, then each
# dependency as a block after a line of '=' (mcap_ros2 needs the blocks to encode).
_SEPARATOR = "=" * 80
_HEADER_DEPENDENCIES = f"""{_SEPARATOR}
MSG: std_msgs/Header
builtin_interfaces/Time stamp
string frame_id
{_SEPARATOR}
MSG: builtin_interfaces/Time
int32 sec
uint32 nanosec
"""
ROS2_COMPRESSED_IMAGE = "sensor_msgs/msg/CompressedImage"
ROS2_IMAGE = "sensor_msgs/msg/Image"
ROS2_SCHEMAS = {
    ROS2_COMPRESSED_IMAGE: "std_msgs/Header header\nstring format\nuint8[] data\n" + _HEADER_DEPENDENCIES,
    ROS2_IMAGE: (
        "std_msgs/Header header\nuint32 height\nuint32 width\nstring encoding\n"
        "uint8 is_bigendian\nuint32 step\nuint8[] data\n" + _HEADER_DEPENDENCIES
    ),
}


def _ros_time(stamp_ns: int) -> dict:
    return {"sec": int(stamp_ns // 1_000_000_000), "nanosec": int(stamp_ns % 1_000_000_000)}


def _pb_time(stamp_ns: int) -> Timestamp:
    return Timestamp(seconds=int(stamp_ns // 1_000_000_000), nanos=int(stamp_ns % 1_000_000_000))


def _rows_with_step(image: np.ndarray, step: int | None) -> tuple[bytes, int]:
    """(h, w[, c]) uint8 -> (row-major bytes with each row padded to `step` bytes, step)."""
    image = np.ascontiguousarray(image)
    if image.dtype != np.uint8:
        raise ValueError(f"raw images must be uint8, got {image.dtype}")
    h = image.shape[0]
    rows = image.reshape(h, -1)
    row_bytes = rows.shape[1]
    if step is None or step == row_bytes:
        return rows.tobytes(), row_bytes
    if step < row_bytes:
        raise ValueError(f"step {step} is shorter than a row of {row_bytes} bytes")
    padded = np.zeros((h, step), dtype=np.uint8)
    padded[:, :row_bytes] = rows
    return padded.tobytes(), step


class Ros2ImageWriter:
    """Context manager writing one MCAP file with any mix of ROS 2 (CDR), protobuf and
    JSON channels. Topics keep the schema of their first message. log_time_ns defaults
    to the stamp (a recorder receives a frame shortly after capture)."""

    def __init__(self, path: str | Path, chunk_size: int = 1024 * 1024):
        self.path = Path(path)
        self._file = open(self.path, "wb")
        self._writer = Writer(self._file, chunk_size=chunk_size)
        self._writer.start(profile="ros2", library="unified-net")
        self._schemas: dict[tuple[str, str], int] = {}
        self._channels: dict[str, int] = {}
        self._encoders: dict[str, Any] = {}
        self._closed = False

    def __enter__(self) -> Ros2ImageWriter:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def close(self) -> None:
        """Write the summary and footer; without it the file reads as cut off mid-write."""
        if not self._closed:
            self._closed = True
            self._writer.finish()
            self._file.close()

    def _channel(self, topic: str, schema_name: str, schema_encoding: str, schema_data: bytes, message_encoding: str) -> int:
        if topic in self._channels:
            return self._channels[topic]
        key = (schema_name, schema_encoding)
        if key not in self._schemas:
            self._schemas[key] = self._writer.register_schema(schema_name, schema_encoding, schema_data)
        self._channels[topic] = self._writer.register_channel(topic, message_encoding, self._schemas[key])
        return self._channels[topic]

    def _add(self, channel_id: int, stamp_ns: int, data: bytes, log_time_ns: int | None) -> None:
        log_time = int(stamp_ns if log_time_ns is None else log_time_ns)
        self._writer.add_message(channel_id, log_time=log_time, data=data, publish_time=log_time)

    def _write_ros2(self, topic: str, schema_name: str, message: dict, stamp_ns: int, log_time_ns: int | None) -> None:
        text = ROS2_SCHEMAS[schema_name]
        channel = self._channel(topic, schema_name, "ros2msg", text.encode(), "cdr")
        if schema_name not in self._encoders:
            self._encoders[schema_name] = serialize_dynamic(schema_name, text)[schema_name]
        self._add(channel, stamp_ns, self._encoders[schema_name](message), log_time_ns)

    def write_record(self, schema: Schema | None, channel: Channel, message: Message) -> None:
        """Copy one message of another MCAP file verbatim (same schema, encoding and bytes)."""
        if schema is None:
            channel_id = self._channels.get(channel.topic)
            if channel_id is None:
                channel_id = self._channels[channel.topic] = self._writer.register_channel(channel.topic, channel.message_encoding, 0)
        else:
            channel_id = self._channel(channel.topic, schema.name, schema.encoding, schema.data, channel.message_encoding)
        self._writer.add_message(channel_id, log_time=message.log_time, data=message.data, publish_time=message.publish_time, sequence=message.sequence)

    def write_compressed(self, topic: str, stamp_ns: int, data: bytes, format: str = "jpeg", frame_id: str = "camera", log_time_ns: int | None = None) -> None:
        """sensor_msgs/msg/CompressedImage with the encoded bytes as they are."""
        message = {"header": {"stamp": _ros_time(stamp_ns), "frame_id": frame_id}, "format": format, "data": bytes(data)}
        self._write_ros2(topic, ROS2_COMPRESSED_IMAGE, message, stamp_ns, log_time_ns)

    def write_raw(self, topic: str, stamp_ns: int, image: np.ndarray, encoding: str, frame_id: str = "camera", log_time_ns: int | None = None, step: int | None = None) -> None:
        """sensor_msgs/msg/Image from an (h, w[, c]) uint8 array already laid out in
        `encoding` (e.g. (h, w, 2) for yuv422); rows padded to `step` bytes when given."""
        data, step = _rows_with_step(image, step)
        message = {
            "header": {"stamp": _ros_time(stamp_ns), "frame_id": frame_id},
            "height": int(image.shape[0]),
            "width": int(image.shape[1]),
            "encoding": encoding,
            "is_bigendian": 0,
            "step": step,
            "data": data,
        }
        self._write_ros2(topic, ROS2_IMAGE, message, stamp_ns, log_time_ns)

    def write_protobuf(self, topic: str, stamp_ns: int, message: Any, log_time_ns: int | None = None) -> None:
        """Any protobuf message (e.g. foxglove.ImageAnnotations), schema taken from its class."""
        cls = type(message)
        schema = build_file_descriptor_set(cls).SerializeToString()
        channel = self._channel(topic, cls.DESCRIPTOR.full_name, "protobuf", schema, "protobuf")
        self._add(channel, stamp_ns, message.SerializeToString(), log_time_ns)

    def write_json(self, topic: str, stamp_ns: int, obj: dict, schema_name: str, log_time_ns: int | None = None) -> None:
        """A JSON-encoded message (bytes values must already be base64 text, as Foxglove expects)."""
        channel = self._channel(topic, schema_name, "jsonschema", b'{"type": "object"}', "json")
        self._add(channel, stamp_ns, json.dumps(obj).encode(), log_time_ns)

    def write_foxglove_compressed(self, topic: str, stamp_ns: int, data: bytes, format: str = "jpeg", frame_id: str = "camera", log_time_ns: int | None = None, encoding: str = "protobuf") -> None:
        """foxglove.CompressedImage in the "protobuf" or "json" message encoding."""
        if encoding == "json":
            obj = {"timestamp": {"sec": stamp_ns // 1_000_000_000, "nsec": stamp_ns % 1_000_000_000}, "frame_id": frame_id, "data": base64.b64encode(bytes(data)).decode(), "format": format}
            self.write_json(topic, stamp_ns, obj, "foxglove.CompressedImage", log_time_ns)
        else:
            message = PbCompressedImage(timestamp=_pb_time(stamp_ns), frame_id=frame_id, data=bytes(data), format=format)
            self.write_protobuf(topic, stamp_ns, message, log_time_ns)

    def write_foxglove_raw(self, topic: str, stamp_ns: int, image: np.ndarray, encoding: str, frame_id: str = "camera", log_time_ns: int | None = None, step: int | None = None, message_encoding: str = "protobuf") -> None:
        """foxglove.RawImage (same layout rules as write_raw) in protobuf or JSON."""
        data, step = _rows_with_step(image, step)
        h, w = int(image.shape[0]), int(image.shape[1])
        if message_encoding == "json":
            obj = {"timestamp": {"sec": stamp_ns // 1_000_000_000, "nsec": stamp_ns % 1_000_000_000}, "frame_id": frame_id, "width": w, "height": h, "encoding": encoding, "step": step, "data": base64.b64encode(data).decode()}
            self.write_json(topic, stamp_ns, obj, "foxglove.RawImage", log_time_ns)
        else:
            message = PbRawImage(timestamp=_pb_time(stamp_ns), frame_id=frame_id, width=w, height=h, encoding=encoding, step=step, data=data)
            self.write_protobuf(topic, stamp_ns, message, log_time_ns)


# ----------------------------------------------------------------------------- reading

FOXGLOVE_COMPRESSED_IMAGE = "foxglove.CompressedImage"
FOXGLOVE_RAW_IMAGE = "foxglove.RawImage"
IMAGE_SCHEMAS = (ROS2_COMPRESSED_IMAGE, ROS2_IMAGE, FOXGLOVE_COMPRESSED_IMAGE, FOXGLOVE_RAW_IMAGE)


class McapReadError(ValueError):
    """The file is not a readable MCAP recording, or holds nothing this reader can use."""


class NoImageTopicError(McapReadError):
    """The recording has no image topic (or not the one asked for); the message lists the
    topics found with their schema names."""


@dataclass(frozen=True)
class ImageMessage:
    """One camera message, still encoded. Compressed: `format` ("jpeg", "png",
    "bgr8; jpeg compressed bgr8") and the file bytes in `data`. Raw: `encoding` (rgb8,
    bgr8, mono8, bayer_*, yuv422, ...), width, height and `step` bytes per row.
    `record` is the original (schema, channel, message) for copying it verbatim."""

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
    record: tuple[Schema | None, Channel, Message] | None = None

    @property
    def compressed(self) -> bool:
        return self.schema_name in (ROS2_COMPRESSED_IMAGE, FOXGLOVE_COMPRESSED_IMAGE)


class JsonDecoderFactory(DecoderFactory):
    """mcap ships no JSON decoder: message bytes -> dict."""

    def decoder_for(self, message_encoding: str, schema: Schema | None) -> Callable[[bytes], Any] | None:
        return json.loads if message_encoding == "json" else None


def _field(msg: Any, name: str) -> Any:
    return msg[name] if isinstance(msg, dict) else getattr(msg, name)


def _stamp_ns(msg: Any, schema_name: str) -> int:
    if schema_name.startswith("sensor_msgs/"):
        t = _field(_field(msg, "header"), "stamp")
        return int(_field(t, "sec")) * 1_000_000_000 + int(_field(t, "nanosec"))
    t = _field(msg, "timestamp")
    if isinstance(t, dict):  # Foxglove JSON: {"sec", "nsec"}
        return int(t.get("sec", 0)) * 1_000_000_000 + int(t.get("nsec", 0))
    return int(t.seconds) * 1_000_000_000 + int(t.nanos)


def _payload(msg: Any) -> bytes:
    data = _field(msg, "data")
    # JSON carries bytes as base64 text (Foxglove's convention).
    return base64.b64decode(data) if isinstance(data, str) else bytes(data)


def image_message(schema_name: str, msg: Any, log_time_ns: int, topic: str, record=None) -> ImageMessage:
    """A decoded message of one of IMAGE_SCHEMAS -> ImageMessage. The capture stamp falls
    back to the log time when the camera left it at zero. Raises KeyError/AttributeError/
    ValueError on a malformed message."""
    stamp = _stamp_ns(msg, schema_name) or log_time_ns
    common = dict(topic=topic, schema_name=schema_name, stamp_ns=stamp, log_time_ns=log_time_ns, data=_payload(msg), record=record)
    if schema_name in (ROS2_COMPRESSED_IMAGE, FOXGLOVE_COMPRESSED_IMAGE):
        return ImageMessage(format=str(_field(msg, "format")), **common)
    return ImageMessage(
        encoding=str(_field(msg, "encoding")),
        width=int(_field(msg, "width")),
        height=int(_field(msg, "height")),
        step=int(_field(msg, "step")),
        **common,
    )


def _describe_topics(channels: dict[str, str]) -> str:
    return ", ".join(f"{t} ({s})" for t, s in sorted(channels.items())) or "none"


class McapImageReader:
    """Iterate the image messages of one MCAP file in log-time order.

    topics: the image topics to read; None = every image topic. After iteration,
    `skipped` counts messages left out by reason and `lost` describes a cut-off tail
    (None when the file was complete). Only image channels are decoded, so channels of
    other types or without a decoder cost nothing."""

    def __init__(self, path: str | Path, topics: Sequence[str] | None = None):
        self.path = Path(path)
        if not self.path.is_file():
            raise FileNotFoundError(f"{self.path}: no such MCAP file")
        self.requested = list(topics) if topics else None
        self.skipped: Counter[str] = Counter()
        self.lost: str | None = None
        self.channels: dict[str, str] = {}  # topic -> schema name, as far as known
        self._factories = [Ros2DecoderFactory(), ProtobufDecoderFactory(), JsonDecoderFactory()]
        self._decoders: dict[int, Callable[[bytes], Any] | None] = {}
        self._summary = self._read_summary()
        if self._summary is not None:
            for ch in self._summary.channels.values():
                schema = self._summary.schemas.get(ch.schema_id)
                self.channels[ch.topic] = schema.name if schema else "no schema"
            self._check_topics(self.image_topics())

    def _read_summary(self):
        with open(self.path, "rb") as f:
            try:
                reader = SeekingReader(f)
            except InvalidMagic as e:
                raise McapReadError(f"{self.path}: not an MCAP file ({e})") from e
            try:
                summary = reader.get_summary()
            except Exception:  # a cut-off file ends in the middle of a record, not in a footer
                return None
        return summary if summary is not None and summary.chunk_indexes else None

    def image_topics(self) -> list[str]:
        """The image topics known so far (all of them once the summary was readable)."""
        return sorted(t for t, s in self.channels.items() if s in IMAGE_SCHEMAS)

    def _check_topics(self, image_topics: list[str]) -> None:
        if not image_topics:
            raise NoImageTopicError(f"{self.path}: no image topic; topics found: {_describe_topics(self.channels)}")
        if self.requested:
            missing = [t for t in self.requested if t not in image_topics]
            if missing:
                raise NoImageTopicError(
                    f"{self.path}: no image topic {', '.join(missing)}; image topics: {', '.join(image_topics)}; "
                    f"all topics: {_describe_topics(self.channels)}"
                )

    def _wanted(self, schema: Schema | None, channel: Channel) -> bool:
        if schema is None or schema.name not in IMAGE_SCHEMAS:
            return False
        return self.requested is None or channel.topic in self.requested

    def _decode(self, schema: Schema, channel: Channel, message: Message) -> ImageMessage | None:
        if channel.id not in self._decoders:
            decoder = None
            for factory in self._factories:
                try:
                    decoder = factory.decoder_for(channel.message_encoding, schema)
                except Exception as e:  # a schema text the library cannot parse (e.g. ros2idl dialects)
                    log.warning("%s: cannot decode topic %s (%s): %s", self.path, channel.topic, schema.name, e)
                if decoder is not None:
                    break
            self._decoders[channel.id] = decoder
        decoder = self._decoders[channel.id]
        if decoder is None:
            self.skipped[f"no decoder for {channel.topic} ({channel.message_encoding}, schema {schema.encoding})"] += 1
            return None
        try:
            return image_message(schema.name, decoder(message.data), message.log_time, channel.topic, (schema, channel, message))
        except Exception:  # one bad message (truncated CDR, wrong field types) must not end the run
            self.skipped[f"malformed {schema.name} message"] += 1
            return None

    def __iter__(self) -> Iterator[ImageMessage]:
        if self._summary is not None:
            yield from self._iter_indexed()
        else:
            yield from self._iter_stream()

    def _iter_indexed(self) -> Iterator[ImageMessage]:
        topics = self.requested or self.image_topics()
        with open(self.path, "rb") as f:
            for schema, channel, message in SeekingReader(f).iter_messages(topics=topics, log_time_order=True):
                if self._wanted(schema, channel):
                    item = self._decode(schema, channel, message)
                    if item is not None:
                        yield item

    def _iter_stream(self) -> Iterator[ImageMessage]:
        """Linear read for files without a usable summary: every complete record, then a
        warning for the unreadable tail."""
        size = self.path.stat().st_size
        schemas: dict[int, Schema] = {}
        channels: dict[int, Channel] = {}
        with open(self.path, "rb") as f:
            good_end = f.tell()
            records = StreamReader(f, skip_magic=False).records
            while True:
                try:
                    record = next(records)
                except StopIteration:
                    break
                except Exception as e:  # EndOfFile, a short chunk, a bad length: the file was cut off here
                    lost = size - good_end
                    self.lost = f"the last {lost} bytes ({100.0 * lost / max(1, size):.1f}% of the file) after byte {good_end} are incomplete ({type(e).__name__}); messages in them are lost"
                    log.warning("%s: recording cut off: %s", self.path, self.lost)
                    break
                good_end = f.tell()
                if isinstance(record, Schema):
                    schemas[record.id] = record
                elif isinstance(record, Channel):
                    channels[record.id] = record
                    schema = schemas.get(record.schema_id)
                    self.channels[record.topic] = schema.name if schema else "no schema"
                elif isinstance(record, Message):
                    channel = channels.get(record.channel_id)
                    if channel is None:
                        self.skipped["message before its channel"] += 1
                        continue
                    schema = schemas.get(channel.schema_id)
                    if self._wanted(schema, channel):
                        item = self._decode(schema, channel, record)
                        if item is not None:
                            yield item
        self._check_topics(self.image_topics())
