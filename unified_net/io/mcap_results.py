"""Write inference results as an MCAP file that Foxglove shows as image overlays.

In: per frame a `SourceFrame` and its `Frame` (original-image pixels). Out: an MCAP
with the original image messages (copied verbatim from an MCAP input; from a folder or
video as foxglove.CompressedImage) and, on `<topic>/annotations`, a
`foxglove.ImageAnnotations` with the same capture timestamp: a circle and a label per
detection, a closed polyline per box, keypoints as points and the skeleton as a line
list per robot, the field boundary as a line strip; on `<topic>/segmentation` the
segmentation as a foxglove.CompressedImage (PNG, RGBA in the class colours, background
transparent) of the image's size, the same stamp and frame_id, for Foxglove's image panel
as a layer of its own. With `keep` (an input MCAP and the topics already written) every other
message of the input is copied beside them at close, verbatim, so the recording keeps its
CameraInfo, TF and the rest. Stamps are integer nanoseconds.
"""

from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np
from foxglove_schemas_protobuf.CircleAnnotation_pb2 import CircleAnnotation
from foxglove_schemas_protobuf.Color_pb2 import Color
from foxglove_schemas_protobuf.ImageAnnotations_pb2 import ImageAnnotations
from foxglove_schemas_protobuf.Point2_pb2 import Point2
from foxglove_schemas_protobuf.PointsAnnotation_pb2 import PointsAnnotation
from foxglove_schemas_protobuf.TextAnnotation_pb2 import TextAnnotation

from unified_net.core.results import Detections, Frame, RobotPoses, Segmentation
from unified_net.io.colors import BOUNDARY_COLOR, POSE_COLOR, SEGMENTATION_COLORS, detection_color
from unified_net.io.image_sources import SourceFrame
from unified_net.io.mcap_io import Ros2ImageWriter, _pb_time

FRAME_PERIOD_NS = 33_333_333  # time step given to frames of a folder, which have no stamps


def _color(rgb: tuple[int, ...], alpha: float = 1.0) -> Color:
    return Color(r=rgb[0] / 255.0, g=rgb[1] / 255.0, b=rgb[2] / 255.0, a=alpha)


def _points(xy) -> list[Point2]:
    return [Point2(x=float(x), y=float(y)) for x, y in xy]


def annotations_topic(topic: str) -> str:
    return f"{topic.rstrip('/')}/annotations"


def segmentation_topic(topic: str) -> str:
    return f"{topic.rstrip('/')}/segmentation"


def segmentation_png(result: Segmentation) -> bytes:
    """A Segmentation -> PNG bytes of an (H, W, 4) image in the class colours (RGBA; classes
    without a colour grey), background transparent."""
    lut = np.array([SEGMENTATION_COLORS.get(c, (128, 128, 128, 255)) for c in result.classes], np.uint8)
    rgba = lut[np.minimum(result.labels, len(lut) - 1)]
    ok, png = cv2.imencode(".png", cv2.cvtColor(rgba, cv2.COLOR_RGBA2BGRA))
    if not ok:
        raise ValueError("the segmentation could not be encoded as PNG")
    return png.tobytes()


def encoded_image(source: SourceFrame) -> tuple[bytes, str]:
    """A frame's image as (bytes, Foxglove format): the camera's own JPEG/PNG, else (video and
    live frames) encoded as JPEG, which keeps files and streams small."""
    data, fmt = source.encoded, (source.media_type or "").removeprefix("image/")
    if data is None or not fmt:
        data, fmt = cv2.imencode(".jpg", np.ascontiguousarray(source.image), [cv2.IMWRITE_JPEG_QUALITY, 90])[1].tobytes(), "jpeg"
    return data, fmt


def image_annotations(frame: Frame, stamp_ns: int) -> ImageAnnotations:
    """One Frame -> foxglove.ImageAnnotations stamped like its image."""
    ts = _pb_time(stamp_ns)
    ann = ImageAnnotations()
    # Every result made of point detections: the built-in Detections (best first over the
    # tasks, as the JSON line lists them) and then a plugin's own types with `items`.
    points = list(frame.detections) + [d for r in frame.results.values() if not isinstance(r, Detections) for d in getattr(r, "items", ())]
    for d in points:
        color = detection_color(d.cls)
        ann.circles.append(CircleAnnotation(timestamp=ts, position=Point2(x=d.x, y=d.y), diameter=10.0, thickness=2.0, outline_color=_color(color), fill_color=_color(color, 0.3)))
        label, white, shade = f"{d.cls} {d.score:.2f}", _color((255, 255, 255)), _color((0, 0, 0), 0.6)
        ann.texts.append(TextAnnotation(timestamp=ts, position=Point2(x=d.x + 6.0, y=d.y - 6.0), text=label, font_size=12.0, text_color=white, background_color=shade))
        if d.box is not None:
            x1, y1, x2, y2 = d.box
            ann.points.append(PointsAnnotation(timestamp=ts, type=PointsAnnotation.LINE_LOOP, points=_points([(x1, y1), (x2, y1), (x2, y2), (x1, y2)]), outline_color=_color(color), thickness=2.0))
    for robot, skeleton in ((robot, poses.skeleton) for poses in frame.of_type(RobotPoses) for robot in poses.robots):
        kps, present = robot.keypoints, robot.present()
        ann.points.append(PointsAnnotation(timestamp=ts, type=PointsAnnotation.POINTS, points=_points(kps[present, :2]), outline_color=_color(POSE_COLOR), thickness=5.0))
        pairs = [(kps[a, :2], kps[b, :2]) for a, b in skeleton if present[a] and present[b]]
        if pairs:
            ann.points.append(PointsAnnotation(timestamp=ts, type=PointsAnnotation.LINE_LIST, points=_points([p for pair in pairs for p in pair]), outline_color=_color(POSE_COLOR), thickness=2.0))
    if frame.field_boundary is not None and len(frame.field_boundary) >= 2:
        ann.points.append(PointsAnnotation(timestamp=ts, type=PointsAnnotation.LINE_STRIP, points=_points(frame.field_boundary), outline_color=_color(BOUNDARY_COLOR), thickness=2.0))
    return ann


class McapResultsWriter:
    """Context manager: log(source, frame, timings_ms) per frame, close() to finish the file."""

    def __init__(self, path: str | Path, keep: tuple[Path, list[str]] | None = None):
        self.path = Path(path)
        self._writer = Ros2ImageWriter(self.path)
        self._keep = keep

    def __enter__(self) -> McapResultsWriter:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def close(self) -> None:
        if self._keep is not None:
            self._copy_other_topics(*self._keep)
            self._keep = None
        self._writer.close()

    def _copy_other_topics(self, source: Path, written: list[str]) -> None:
        """Every message of `source` (an MCAP file) on a topic other than `written` and the
        topics this writer made, copied verbatim (its schema, encoding, bytes and times)."""
        from mcap.reader import make_reader

        ours = set(written) | {annotations_topic(t) for t in written} | {segmentation_topic(t) for t in written}
        with open(source, "rb") as f:
            for schema, channel, message in make_reader(f).iter_messages(log_time_order=False):
                if channel.topic not in ours:
                    self._writer.write_record(schema, channel, message)

    def log(self, source: SourceFrame, frame: Frame, timings_ms: dict[str, float]) -> None:
        stamp = source.stamp_ns if source.stamp_ns is not None else source.index * FRAME_PERIOD_NS
        log_time = source.log_time_ns if source.log_time_ns is not None else stamp
        if source.message is not None and source.message.record is not None:
            self._writer.write_record(*source.message.record)
        else:
            data, fmt = encoded_image(source)
            self._writer.write_foxglove_compressed(source.topic, stamp, data, format=fmt, log_time_ns=log_time)
        self._writer.write_protobuf(annotations_topic(source.topic), stamp, image_annotations(frame, stamp), log_time_ns=log_time)
        segmentation = frame.of_type(Segmentation)
        if segmentation:
            frame_id = source.message.frame_id if source.message is not None and getattr(source.message, "frame_id", None) else "camera"
            self._writer.write_foxglove_compressed(segmentation_topic(source.topic), stamp, segmentation_png(segmentation[0]), format="png", frame_id=frame_id, log_time_ns=log_time)
