"""Write MCAP recordings: camera images as a robot records them (ROS 2 CDR, Foxglove
protobuf or JSON channels) and results as `foxglove.ImageAnnotations`.

In: image bytes (JPEG/PNG) or (h, w[, c]) uint8 arrays, stamps in integer nanoseconds
since the epoch. Out: an MCAP file any MCAP tool (Foxglove, rerun, ros2 bag) reads.
"""

from __future__ import annotations

import base64
import json
from pathlib import Path
from typing import Any

import numpy as np
from foxglove_schemas_protobuf.CompressedImage_pb2 import CompressedImage as PbCompressedImage
from foxglove_schemas_protobuf.RawImage_pb2 import RawImage as PbRawImage
from google.protobuf.timestamp_pb2 import Timestamp
from mcap.writer import Writer
from mcap_protobuf.schema import build_file_descriptor_set
from mcap_ros2._dynamic import serialize_dynamic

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
