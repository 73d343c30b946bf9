"""Read camera images out of MCAP recordings and write MCAP files (images as a robot
records them, results as `foxglove.ImageAnnotations`).

Reading: an MCAP path -> a LogReader (see log_reader) of `ImageMessage`s (topic, capture stamp and log time in integer
nanoseconds since the epoch, the still-encoded image payload) in log-time order, from
ROS 2 `sensor_msgs/msg/CompressedImage` / `Image` and `foxglove.CompressedImage` /
`RawImage` (protobuf or JSON). Writing: image bytes (JPEG/PNG) or (h, w[, c]) uint8
arrays -> an MCAP file any MCAP tool (Foxglove, rerun, ros2 bag) reads.
"""

from __future__ import annotations

import base64
import contextlib
import functools
import json
import logging
from collections.abc import Collection, Iterator, Sequence
from pathlib import Path
from typing import Any, Callable

import numpy as np
from foxglove_schemas_protobuf.CompressedImage_pb2 import CompressedImage as PbCompressedImage
from foxglove_schemas_protobuf.RawImage_pb2 import RawImage as PbRawImage
from google.protobuf.timestamp_pb2 import Timestamp
from mcap._message_queue import make_message_queue
from mcap.data_stream import ReadDataStream
from mcap.decoder import DecoderFactory
from mcap.exceptions import EndOfFile, McapError
from mcap.reader import SeekingReader, _chunks_matching_topics
from mcap.records import Channel, Chunk, ChunkIndex, Message, Schema
from mcap.stream_reader import StreamReader, breakup_chunk
from mcap.writer import Writer
from mcap_protobuf.decoder import DecoderFactory as ProtobufDecoderFactory
from mcap_protobuf.schema import build_file_descriptor_set
from mcap_ros2.decoder import DecoderFactory as Ros2DecoderFactory

from unified_net.io.log_reader import (  # noqa: F401  (re-exported: the names callers of this module know)
    FOXGLOVE_COMPRESSED_IMAGE,
    FOXGLOVE_RAW_IMAGE,
    IMAGE_SCHEMAS,
    MCAP_MAGIC,
    ROS2_COMPRESSED_IMAGE,
    ROS2_IMAGE,
    ImageMessage,
    LogReader,
    LogReadError,
    LogRecord,
    NoDecoderError,
    NoImageTopicError,
    image_message,
    split_ns,
)

log = logging.getLogger(__name__)

# A chunk is decompressed whole, so a few KB of zstd can ask for GBs: writers chunk at 1-8 MiB
# (rosbag2's default 768 KiB, the mcap library's 1 MiB), and 50 MP of raw RGB is 150 MiB.
MAX_CHUNK_BYTES = 256 << 20

ROS2_CAMERA_INFO = "sensor_msgs/msg/CameraInfo"
ROS2_TF = "tf2_msgs/msg/TFMessage"
ROS2_SCHEMAS = (ROS2_CAMERA_INFO, ROS2_TF, ROS2_COMPRESSED_IMAGE, ROS2_IMAGE)  # the ROS 2 types this writer writes


@functools.cache
def _typestore():
    """rosbags' ROS 2 (Humble) type store: the message definitions and the CDR encoder."""
    from rosbags.typesys import Stores, get_typestore

    return get_typestore(Stores.ROS2_HUMBLE)


def ros2_msgdef(typename: str) -> str:
    """A type's message definition as rosbag2 stores it (its fields, then each dependency)."""
    return _typestore().generate_msgdef(typename, ros_version=2)[0]


_NUMPY_TYPES = {"uint8": np.uint8, "int8": np.int8, "uint16": np.uint16, "int16": np.int16, "uint32": np.uint32, "int32": np.int32,
                "uint64": np.uint64, "int64": np.int64, "float32": np.float32, "float64": np.float64}


def _message(typename: str, value: dict):
    """A plain dict (nested dicts and lists) -> the type store's message object of `typename`,
    field by field from the type's definition (arrays of numbers as numpy arrays)."""
    from rosbags.typesys.base import Nodetype

    ts = _typestore()

    def convert(kind, value):
        node, arg = kind
        if node == Nodetype.NAME:
            return _message(arg, value)
        if node == Nodetype.BASE:
            return value
        inner = arg[0]
        if inner[0] == Nodetype.BASE and inner[1][0] in _NUMPY_TYPES:
            return np.frombuffer(value, np.uint8).copy() if isinstance(value, (bytes, bytearray)) else np.asarray(value, _NUMPY_TYPES[inner[1][0]])
        return [convert(inner, v) for v in value]

    return ts.types[typename](**{name: convert(kind, value[name]) for name, kind in ts.fielddefs[typename][1]})




def _ros_time(stamp_ns: int) -> dict:
    sec, nsec = split_ns(stamp_ns)
    return {"sec": sec, "nanosec": nsec}


def _foxglove_json_time(stamp_ns: int) -> dict:
    sec, nsec = split_ns(stamp_ns)
    return {"sec": sec, "nsec": nsec}


def _pb_time(stamp_ns: int) -> Timestamp:
    sec, nsec = split_ns(stamp_ns)
    return Timestamp(seconds=sec, nanos=nsec)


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
        channel = self._channel(topic, schema_name, "ros2msg", ros2_msgdef(schema_name).encode(), "cdr")
        self._add(channel, stamp_ns, bytes(_typestore().serialize_cdr(_message(schema_name, message), schema_name)), log_time_ns)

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

    def write_camera_info(self, topic: str, stamp_ns: int, width: int, height: int, K: np.ndarray, D: Sequence[float], model: str = "plumb_bob",
                          frame_id: str = "camera", log_time_ns: int | None = None) -> None:
        """sensor_msgs/msg/CameraInfo: K (3, 3) in OpenCV's pixel convention, distortion D of
        `model`; R = identity and P = [K | 0] (a monocular camera)."""
        K = np.asarray(K, dtype=np.float64).reshape(3, 3)
        message = {
            "header": {"stamp": _ros_time(stamp_ns), "frame_id": frame_id}, "height": int(height), "width": int(width),
            "distortion_model": model, "d": [float(v) for v in D], "k": K.ravel().tolist(), "r": np.eye(3).ravel().tolist(),
            "p": np.hstack([K, np.zeros((3, 1))]).ravel().tolist(), "binning_x": 0, "binning_y": 0,
            "roi": {"x_offset": 0, "y_offset": 0, "height": 0, "width": 0, "do_rectify": False},
        }
        self._write_ros2(topic, ROS2_CAMERA_INFO, message, stamp_ns, log_time_ns)

    def write_tf(self, topic: str, stamp_ns: int, transforms: Sequence[tuple[str, str, Sequence[float], Sequence[float]]], log_time_ns: int | None = None) -> None:
        """tf2_msgs/msg/TFMessage of (parent, child, translation xyz m, quaternion xyzw), all stamped stamp_ns."""
        message = {"transforms": [
            {"header": {"stamp": _ros_time(stamp_ns), "frame_id": parent}, "child_frame_id": child,
             "transform": {"translation": dict(zip("xyz", map(float, t))), "rotation": dict(zip("xyzw", map(float, q)))}}
            for parent, child, t, q in transforms
        ]}
        self._write_ros2(topic, ROS2_TF, message, stamp_ns, log_time_ns)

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
            obj = {"timestamp": _foxglove_json_time(stamp_ns), "frame_id": frame_id, "data": base64.b64encode(bytes(data)).decode(), "format": format}
            self.write_json(topic, stamp_ns, obj, "foxglove.CompressedImage", log_time_ns)
        else:
            message = PbCompressedImage(timestamp=_pb_time(stamp_ns), frame_id=frame_id, data=bytes(data), format=format)
            self.write_protobuf(topic, stamp_ns, message, log_time_ns)

    def write_foxglove_raw(
        self, topic: str, stamp_ns: int, image: np.ndarray, encoding: str, frame_id: str = "camera", log_time_ns: int | None = None, step: int | None = None, message_encoding: str = "protobuf"
    ) -> None:
        """foxglove.RawImage (same layout rules as write_raw) in protobuf or JSON."""
        data, step = _rows_with_step(image, step)
        h, w = int(image.shape[0]), int(image.shape[1])
        if message_encoding == "json":
            obj = {"timestamp": _foxglove_json_time(stamp_ns), "frame_id": frame_id, "width": w, "height": h, "encoding": encoding, "step": step, "data": base64.b64encode(data).decode()}
            self.write_json(topic, stamp_ns, obj, "foxglove.RawImage", log_time_ns)
        else:
            message = PbRawImage(timestamp=_pb_time(stamp_ns), frame_id=frame_id, width=w, height=h, encoding=encoding, step=step, data=data)
            self.write_protobuf(topic, stamp_ns, message, log_time_ns)


# ----------------------------------------------------------------------------- reading

McapReadError = LogReadError  # the name this module's callers know


class JsonDecoderFactory(DecoderFactory):
    """mcap ships no JSON decoder: message bytes -> dict."""

    def decoder_for(self, message_encoding: str, schema: Schema | None) -> Callable[[bytes], Any] | None:
        return json.loads if message_encoding == "json" else None


class McapImageReader(LogReader):
    """A LogReader over one MCAP file (see log_reader). With a summary the messages are read
    by index in log-time order and only the chunks of the topics asked for are decoded; a
    file cut off mid-write (no summary) is read record by record up to the last complete
    one, `lost` then describes the tail. check: raise NoImageTopicError at once when the
    summary shows no (or not the requested) image topic."""

    kind = "MCAP file"

    def __init__(self, path: str | Path, topics: Sequence[str] | None = None, check: bool = True):
        super().__init__(path, topics)
        if not self.path.is_file():
            raise FileNotFoundError(f"{self.path}: no such MCAP file")
        size = self.path.stat().st_size
        with open(self.path, "rb") as f:
            head = f.read(len(MCAP_MAGIC))
        if size == 0:
            raise McapReadError(f"{self.path}: empty file (0 bytes), not an MCAP recording")
        if not head.startswith(MCAP_MAGIC[:len(head)]):
            raise McapReadError(f"{self.path}: not an MCAP file (it starts with {head[:8]!r}, not the MCAP magic)")
        if len(head) < len(MCAP_MAGIC):
            raise McapReadError(f"{self.path}: only {size} bytes, cut off inside the MCAP magic: no recording in it")
        self._factories = [Ros2DecoderFactory(), ProtobufDecoderFactory(), JsonDecoderFactory()]
        self._decoders: dict[int, Callable[[bytes], Any] | None] = {}
        self._summary = self._read_summary()
        self.complete = self._summary is not None
        if self._summary is not None:
            for ch in self._summary.channels.values():
                schema = self._summary.schemas.get(ch.schema_id)
                self.channels[ch.topic] = schema.name if schema else "no schema"
            if check:
                self.check_topics()

    def message_counts(self) -> dict[str, int] | None:
        stats = self._summary.statistics if self._summary is not None else None
        if stats is None:
            return None
        counts: dict[str, int] = {}
        for channel_id, n in stats.channel_message_counts.items():
            topic = self._summary.channels[channel_id].topic
            counts[topic] = counts.get(topic, 0) + n
        return counts

    def _read_summary(self):
        with open(self.path, "rb") as f:
            try:
                summary = SeekingReader(f).get_summary()
            except Exception:  # a cut-off file ends in the middle of a record, not in a footer
                return None
        return summary if summary is not None and summary.chunk_indexes else None

    def _decoder(self, schema: Schema, channel: Channel) -> Callable[[bytes], Any] | None:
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
        return self._decoders[channel.id]

    def _record(self, schema: Schema | None, channel: Channel, message: Message) -> LogRecord:
        def decode() -> Any:
            decoder = None if schema is None else self._decoder(schema, channel)
            if decoder is None:
                raise NoDecoderError(f"{channel.message_encoding}, schema {schema.encoding if schema else 'none'}")
            return decoder(message.data)

        return LogRecord(channel.topic, schema.name if schema else "no schema", message.log_time, decode, (schema, channel, message))

    def _records(self, topics: Collection[str] | None) -> Iterator[LogRecord]:
        if topics is not None and not topics:
            return
        if self._summary is not None:
            yield from self._iter_indexed(topics)
        else:
            yield from self._iter_stream(topics)

    def _unchunk(self, chunk: Chunk, offset: int) -> list:
        """The records inside one chunk; [] for a chunk that does not decompress or parse (a
        corrupt zstd/lz4 payload, a bad length inside), noted in `lost`: the other chunks are read."""
        declared = chunk.uncompressed_size
        if chunk.compression == "zstd":  # zstandard allocates the frame header's size, whatever the chunk says
            import zstandard

            with contextlib.suppress(zstandard.ZstdError):
                declared = max(declared, zstandard.frame_content_size(chunk.data))
        if declared > MAX_CHUNK_BYTES:
            self._note_lost(f"the chunk at byte {offset} declares {declared / 2**20:.0f} MiB uncompressed, above the limit of {MAX_CHUNK_BYTES >> 20} MiB; its messages are lost")
            return []
        try:
            return breakup_chunk(chunk)
        except Exception as e:  # zstandard.ZstdError, lz4's RuntimeError, EndOfFile, struct.error: the chunk's bytes are damaged
            self._note_lost(f"the chunk at byte {offset} is unreadable ({type(e).__name__}); its messages are lost")
            return []

    def _note_lost(self, problem: str, cut: bool = False) -> None:
        if self.lost and problem in self.lost:
            return  # found again by a later pass over the file
        self.lost = problem if not self.lost else f"{self.lost}; {problem}"
        log.warning("%s: %s%s", self.path, "recording cut off: " if cut else "", problem)

    def _iter_indexed(self, topics: Collection[str] | None) -> Iterator[LogRecord]:
        """By the chunk index, in log-time order (the mcap library's SeekingReader loop, with
        each chunk read on its own so that a damaged one loses only its own messages)."""
        summary, wanted = self._summary, None if topics is None else list(topics)
        queue = make_message_queue(log_time_order=True)
        for chunk_index in _chunks_matching_topics(summary, wanted, None, None):
            queue.push(chunk_index)
        with open(self.path, "rb") as f:
            while queue:
                item = queue.pop()
                if not isinstance(item, ChunkIndex):
                    yield self._record(*item[0])
                    continue
                try:
                    f.seek(item.chunk_start_offset + 1 + 8)
                    chunk = Chunk.read(ReadDataStream(f))
                except (McapError, EndOfFile, ValueError, OSError) as e:  # the index points past the data: a chunk record cut short
                    chunk = None
                    self._note_lost(f"the chunk at byte {item.chunk_start_offset} is unreadable ({type(e).__name__}); its messages are lost")
                records = self._unchunk(chunk, item.chunk_start_offset) if chunk is not None else []
                for index, record in enumerate(records):
                    if isinstance(record, Message) and record.channel_id in summary.channels:
                        channel = summary.channels[record.channel_id]
                        if wanted is None or channel.topic in wanted:
                            queue.push(((summary.schemas.get(channel.schema_id), channel, record), item.chunk_start_offset, index))

    def _iter_stream(self, topics: Collection[str] | None) -> Iterator[LogRecord]:
        """Linear read for files without a usable summary: every complete record, then a
        warning for the unreadable tail."""
        size = self.path.stat().st_size
        schemas: dict[int, Schema] = {}
        channels: dict[int, Channel] = {}
        with open(self.path, "rb") as f:
            good_end = f.tell()
            records = StreamReader(f, skip_magic=False, emit_chunks=True).records
            while True:
                try:
                    record = next(records)
                except StopIteration:
                    break
                except Exception as e:  # EndOfFile, a short chunk, a bad length: the file was cut off here
                    lost = size - good_end
                    share = 100.0 * lost / max(1, size)
                    self._note_lost(f"the last {lost} bytes ({share:.1f}% of the file) after byte {good_end} are incomplete ({type(e).__name__}); messages in them are lost", cut=True)
                    break
                start, good_end = good_end, f.tell()
                for inner in self._unchunk(record, start) if isinstance(record, Chunk) else [record]:
                    yield from self._stream_record(inner, schemas, channels, topics)

    def _stream_record(self, record, schemas: dict[int, Schema], channels: dict[int, Channel], topics: Collection[str] | None) -> Iterator[LogRecord]:
        """One record of a linear read: a schema or channel is kept, a message of a wanted topic yielded."""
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
            elif topics is None or channel.topic in topics:
                yield self._record(schemas.get(channel.schema_id), channel, record)
