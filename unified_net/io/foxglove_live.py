"""Stream inference results live to Foxglove: the Foxglove SDK's WebSocket server.

In: per frame a `SourceFrame` and its `Frame` (original-image pixels), as every writer gets
them. Out, to each connected Foxglove app (Open connection -> Foxglove WebSocket,
ws://HOST:PORT), protobuf messages with Foxglove's own schemas, the topics the annotated
MCAP has (io.mcap_results):
  <topic>                 foxglove.CompressedImage (the camera's own JPEG/PNG, else JPEG)
  <topic>/annotations     foxglove.ImageAnnotations (image_annotations: the MCAP's overlays)
  /field/scene            foxglove.SceneUpdate, when detections have ground positions: one
                          sphere per detection (class colours) in the ground frame (the TF frame the positions are in, else "field"),
                          and the league's field lines
Nothing is buffered for clients that connect late beyond the SDK's per-client backlog: a
client sees the frames from when it subscribes.
"""

from __future__ import annotations

from collections.abc import Sequence

import foxglove
from foxglove_schemas_protobuf.Color_pb2 import Color
from foxglove_schemas_protobuf.CompressedImage_pb2 import CompressedImage
from foxglove_schemas_protobuf.ImageAnnotations_pb2 import ImageAnnotations
from foxglove_schemas_protobuf.LinePrimitive_pb2 import LinePrimitive
from foxglove_schemas_protobuf.Point3_pb2 import Point3
from foxglove_schemas_protobuf.Pose_pb2 import Pose
from foxglove_schemas_protobuf.Quaternion_pb2 import Quaternion
from foxglove_schemas_protobuf.SceneEntity_pb2 import SceneEntity
from foxglove_schemas_protobuf.SceneUpdate_pb2 import SceneUpdate
from foxglove_schemas_protobuf.SpherePrimitive_pb2 import SpherePrimitive
from foxglove_schemas_protobuf.Vector3_pb2 import Vector3
from google.protobuf.duration_pb2 import Duration
from google.protobuf.message import Message
from mcap_protobuf.schema import build_file_descriptor_set

from unified_net.core.field import FieldSpec
from unified_net.core.results import Frame
from unified_net.io.colors import detection_color
from unified_net.io.image_sources import SourceFrame
from unified_net.io.mcap_io import _pb_time as pb_time
from unified_net.io.mcap_results import FRAME_PERIOD_NS, annotations_topic, encoded_image, image_annotations
from unified_net.io.rerun_log import FIELD_LINE_COLOR, field_strips

SCENE_TOPIC = "/field/scene"
SCENE_FRAME = "field"


def _color(rgb, alpha: float = 1.0) -> Color:
    return Color(r=rgb[0] / 255.0, g=rgb[1] / 255.0, b=rgb[2] / 255.0, a=alpha)


def field_scene(frame: Frame, stamp_ns: int, field: FieldSpec | None = None) -> SceneUpdate | None:
    """A frame's ground positions -> foxglove.SceneUpdate (one entity per topic: a sphere per
    detection, class colours; with `field`, its lines), or None when no detection has one."""
    on_ground = [d for d in frame.detections if d.ground is not None]
    if not on_ground:
        return None
    ts = pb_time(stamp_ns)
    identity = Pose(position=Vector3(x=0.0, y=0.0, z=0.0), orientation=Quaternion(x=0.0, y=0.0, z=0.0, w=1.0))
    spheres = [SpherePrimitive(pose=Pose(position=Vector3(x=float(d.ground[0]), y=float(d.ground[1]), z=0.1), orientation=identity.orientation),
                               size=Vector3(x=0.2, y=0.2, z=0.2), color=_color(detection_color(d.cls))) for d in on_ground]  # fmt: skip
    lines = []
    if field is not None:
        lines = [LinePrimitive(type=LinePrimitive.LINE_STRIP, pose=identity, thickness=0.05, scale_invariant=False, color=_color(FIELD_LINE_COLOR),
                               points=[Point3(x=float(x), y=float(y), z=0.0) for x, y, _ in strip]) for strip in field_strips(field)]  # fmt: skip
    entity = SceneEntity(timestamp=ts, frame_id=frame.ground_frame or SCENE_FRAME, id=f"detections{frame.topic or ''}", lifetime=Duration(seconds=0), frame_locked=False, spheres=spheres, lines=lines)
    return SceneUpdate(entities=[entity])


class FoxgloveLive:
    """Writer: log(source, frame, timings_ms) sends each frame to the connected Foxglove apps;
    close() stops the server. host/port: where the WebSocket server listens (port 0: any
    free one; `port` then says which); topics: the image topics known up front."""

    def __init__(self, port: int, host: str = "0.0.0.0", field: FieldSpec | None = None, topics: Sequence[str] = ()):
        self.field = field
        self.context = foxglove.Context()
        self.server = foxglove.start_server(name="unified-net", host=host, port=port, context=self.context)
        self.port = self.server.port
        self._channels: dict[str, foxglove.Channel] = {}
        # The known topics' channels exist before the first client: a subscription that races
        # the advertisement of a channel made mid-stream can be refused as "unknown channel".
        for topic in topics:
            self._channel(topic, CompressedImage)
            self._channel(annotations_topic(topic), ImageAnnotations)

    def __enter__(self) -> FoxgloveLive:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def close(self) -> None:
        if self.server is not None:
            self.server.stop()
            self.server = None

    def _channel(self, topic: str, cls: type[Message]) -> foxglove.Channel:
        """The topic's channel (protobuf, the message class's schema), advertised when first made."""
        channel = self._channels.get(topic)
        if channel is None:
            schema = foxglove.Schema(name=cls.DESCRIPTOR.full_name, encoding="protobuf", data=build_file_descriptor_set(cls).SerializeToString())
            channel = self._channels[topic] = foxglove.Channel(topic, schema=schema, message_encoding="protobuf", context=self.context)
        return channel

    def _send(self, topic: str, message: Message, log_time_ns: int) -> None:
        self._channel(topic, type(message)).log(message.SerializeToString(), log_time=log_time_ns)

    def log(self, source: SourceFrame, frame: Frame, timings_ms: dict[str, float]) -> None:
        stamp = source.stamp_ns if source.stamp_ns is not None else source.index * FRAME_PERIOD_NS
        data, fmt = encoded_image(source)
        self._send(source.topic, CompressedImage(timestamp=pb_time(stamp), frame_id="camera", data=data, format=fmt), stamp)
        self._send(annotations_topic(source.topic), image_annotations(frame, stamp), stamp)
        scene = field_scene(frame, stamp, self.field)
        if scene is not None:
            self._send(SCENE_TOPIC, scene, stamp)
