"""Write inference results into a rerun recording (.rrd) for the rerun viewer.

In: per frame a `SourceFrame` (the camera image, its topic, index and capture stamp in
ns), the `Frame` of results in original-image pixels and stage timings in ms. Out: one
.rrd with, per camera topic T (entity paths use the task vocabulary):
  /T/image                    the camera's own JPEG/PNG bytes (EncodedImage) or rr.Image
  /T/ball_goal                detection anchors as Points2D (class label + score)
  /T/ball_goal/boxes          Boxes2D, when the head regresses box sizes
  /T/robot_pose               all robots as one Points2D: class id n = the n-th robot of the
                              frame (best first), keypoint ids (each robot's skeleton drawn)
  /T/field_lines              SegmentationImage at image resolution, class colours
  /T/field_boundary           LineStrips2D
  /timing/<stage>             Scalars in ms (decode, preprocess, network, parse, log)
and, when the log places the camera (CameraInfo + TF, see geometry; `field`, the league's FieldSpec, given):
  /T                          Transform3D (camera pose in the ground frame) + Pinhole: the
                              image and its overlays drawn in the camera's frustum
  /field/lines                the league's field lines (LineStrips3D, z = 0), static
  /field/T/ball_goal          detections' ground positions as Points3D, class colours
timelines "frame" (index in the topic) and "capture_time" (the message's own stamp),
and a default blueprint: the camera views with the overlays beside a timing plot (and a
top-down 3D field view when there is geometry).
The timings are sent in columns of `timing_batch` frames (and the rest at close): the same
rows, for a fraction of the per-call cost.
"""

from __future__ import annotations

import time
import uuid
from collections.abc import Sequence
from pathlib import Path

import numpy as np
import rerun as rr
import rerun.blueprint as rrb

from unified_net.core.field import FieldSpec, field_lines
from unified_net.core.results import Frame
from unified_net.core.vocab import DETECTION_CLASSES, KEYPOINT_NAMES, SEGMENTATION_CLASSES, SKELETON
from unified_net.io.colors import BOUNDARY_COLOR, POSE_COLOR, SEGMENTATION_COLORS, detection_color
from unified_net.io.image_sources import SourceFrame

APPLICATION_ID = "unified-net"
TIMING_ROOT = "/timing"
FIELD_ROOT = "/field"
FIELD_LINE_COLOR = (240, 240, 240)
ROBOT_CLASSES = 10  # skeleton classes in the legend up front (the parser's default max_robots)
# Packed 0xRRGGBBAA: rerun converts tuples per call, a packed array is a cheap copy.
_BOUNDARY_RGBA = np.array([(BOUNDARY_COLOR[0] << 24) | (BOUNDARY_COLOR[1] << 16) | (BOUNDARY_COLOR[2] << 8) | 0xFF], dtype=np.uint32)


def topic_root(topic: str) -> str:
    """ROS topic ("/camera/image/compressed") -> entity path with each part escaped."""
    parts = [rr.escape_entity_path_part(p) for p in topic.split("/") if p]
    return "/" + "/".join(parts or ["camera"])


def blueprint(topics: Sequence[str], field: FieldSpec | None = None) -> rrb.Blueprint:
    """Camera view(s) with all overlays on the left, the timing plot on the right; with a
    field, a top-down 3D view of it (ground positions, camera frustums) between them."""
    views = [rrb.Spatial2DView(origin=topic_root(t), name=t) for t in topics]
    camera = views[0] if len(views) == 1 else rrb.Tabs(*views) if views else rrb.Spatial2DView(origin="/")
    timing = rrb.TimeSeriesView(origin=TIMING_ROOT, name="timing (ms)")
    if field is None:
        layout = rrb.Horizontal(camera, timing, column_shares=[3, 1])
    else:
        eye = rrb.EyeControls3D(position=(0.0, -0.01, 1.3 * field.length), look_target=(0.0, 0.0, 0.0), eye_up=(0.0, 1.0, 0.0))
        top = rrb.Spatial3DView(origin="/", name="field (top-down)", contents=[f"{FIELD_ROOT}/**"] + [f"{topic_root(t)}/**" for t in topics], eye_controls=eye)
        layout = rrb.Horizontal(camera, rrb.Vertical(top, timing, row_shares=[3, 1]), column_shares=[1, 1])
    return rrb.Blueprint(layout, rrb.TimePanel(timeline="frame"), collapse_panels=False)


def field_strips(spec: FieldSpec) -> list[np.ndarray]:
    """The league's field markings as (N, 3) polylines at z = 0, metres."""
    strips = [np.array([(a[0], a[1], 0.0), (b[0], b[1], 0.0)]) for a, b in field_lines(spec)]
    angle = np.linspace(0, 2 * np.pi, 65)
    r = spec.centre_circle_diameter / 2 - spec.line_width / 2
    strips.append(np.column_stack([r * np.cos(angle), r * np.sin(angle), np.zeros_like(angle)]))
    return strips


class RerunLogger:
    """Log frames into `path` (.rrd). `topics` known up front shape the blueprint; a topic
    first seen later is added by re-sending it. Call close() (or use `with`) to finish
    the file; everything logged before close is in it."""

    def __init__(self, path: str | Path, topics: Sequence[str] = (), application_id: str = APPLICATION_ID, timing_batch: int = 30, field: FieldSpec | None = None):
        self.path = Path(path)
        self.topics: list[str] = list(topics)
        self.field = field
        self.rec = rr.RecordingStream(application_id, recording_id=str(uuid.uuid4()))
        self.rec.save(self.path, default_blueprint=blueprint(self.topics, self.field))
        if self.field is not None:
            self.rec.log(f"{FIELD_ROOT}/lines", rr.LineStrips3D(field_strips(self.field), colors=FIELD_LINE_COLOR, radii=0.025), static=True)
        self._classes: dict[str, int] = {c: i for i, c in enumerate(DETECTION_CLASSES)}
        self._initialised: set[str] = set()
        self._robot_classes = ROBOT_CLASSES
        self._shown: set[str] = set()  # optional overlay entities that hold something
        self._timing_batch = max(1, int(timing_batch))
        self._timings: list[tuple[int, int | None, dict[str, float]]] = []  # (frame, stamp ns, ms per stage)
        self._closed = False
        for topic in self.topics:  # legends up front: the first frame costs no more than the rest
            self._init_topic(topic, topic_root(topic))

    def __enter__(self) -> RerunLogger:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def close(self) -> None:
        if not self._closed:
            self._closed = True
            self._send_timings()
            self.rec.flush()
            self.rec.disconnect()

    def _class_context(self) -> rr.AnnotationContext:
        return rr.AnnotationContext([rr.AnnotationInfo(i, c, detection_color(c)) for c, i in self._classes.items()])

    def _init_topic(self, topic: str, root: str) -> None:
        self._initialised.add(topic)
        if topic not in self.topics:
            self.topics.append(topic)
            self.rec.send_blueprint(blueprint(self.topics, self.field))
        self.rec.log(f"{root}/ball_goal", self._class_context(), static=True)
        if self.field is not None:
            self.rec.log(f"{FIELD_ROOT}{root}/ball_goal", self._class_context(), static=True)
        self.rec.log(f"{root}/robot_pose", self._robot_context(), static=True)
        seg = [rr.AnnotationInfo(i, name, SEGMENTATION_COLORS.get(name, (128, 128, 128, 255))) for i, name in enumerate(SEGMENTATION_CLASSES)]
        self.rec.log(f"{root}/field_lines", rr.AnnotationContext(seg), static=True)

    def _robot_context(self) -> rr.AnnotationContext:
        """One class per robot rank: the viewer connects keypoints of the same class id, so
        every robot of the one entity gets its own skeleton."""
        keypoints = [rr.AnnotationInfo(k, name) for k, name in enumerate(KEYPOINT_NAMES)]
        return rr.AnnotationContext(
            [rr.ClassDescription(info=rr.AnnotationInfo(n, f"robot {n}", POSE_COLOR), keypoint_annotations=keypoints, keypoint_connections=list(SKELETON)) for n in range(self._robot_classes)]
        )

    def _class_id(self, cls: str, root: str) -> int:
        if cls not in self._classes:  # a task trained on extra classes: extend the legend
            self._classes[cls] = len(self._classes)
            self.rec.log(f"{root}/ball_goal", self._class_context(), static=True)
            if self.field is not None:
                self.rec.log(f"{FIELD_ROOT}{root}/ball_goal", self._class_context(), static=True)
        return self._classes[cls]

    def _log_or_clear(self, path: str, archetype: object | None) -> None:
        """Overlays are latest-at in the viewer: an overlay absent from this frame must be
        cleared, or the last frame's would stay on screen."""
        if archetype is not None:
            self.rec.log(path, archetype)
            self._shown.add(path)
        elif path in self._shown:
            self.rec.log(path, rr.Clear(recursive=False))
            self._shown.discard(path)

    def log(self, source: SourceFrame, frame: Frame, timings_ms: dict[str, float]) -> None:
        """One frame: its image, all results and the stage timings (plus this logging's own)."""
        t0 = time.perf_counter()
        root = topic_root(source.topic)
        if source.topic not in self._initialised:
            self._init_topic(source.topic, root)
        rec = self.rec
        rec.set_time("frame", sequence=source.index)
        if source.stamp_ns is not None:
            rec.set_time("capture_time", timestamp=np.datetime64(int(source.stamp_ns), "ns"))

        if source.encoded is not None and source.media_type is not None:
            rec.log(f"{root}/image", rr.EncodedImage(contents=source.encoded, media_type=source.media_type))
        else:
            rec.log(f"{root}/image", rr.Image(source.image, color_model="BGR"))

        dets = frame.detections
        ids = [self._class_id(d.cls, root) for d in dets]
        labels = [f"{d.cls} {d.score:.2f}" for d in dets]
        rec.log(
            f"{root}/ball_goal",
            rr.Points2D(np.array([[d.x, d.y] for d in dets], dtype=np.float32).reshape(-1, 2), class_ids=ids, labels=labels, radii=4.0),
        )
        boxed = [i for i, d in enumerate(dets) if d.box is not None]
        boxes = None
        if boxed:
            boxes = rr.Boxes2D(
                array=np.array([dets[i].box for i in boxed], dtype=np.float32),
                array_format=rr.Box2DFormat.XYXY,
                class_ids=[ids[i] for i in boxed],
                labels=[labels[i] for i in boxed],
            )
        self._log_or_clear(f"{root}/ball_goal/boxes", boxes)
        if self.field is not None:
            self._log_geometry(source, root, dets, ids, labels)

        if len(frame.robots) > self._robot_classes:  # more robots than the legend has skeletons
            self._robot_classes = len(frame.robots)
            for topic in self._initialised:
                rec.log(f"{topic_root(topic)}/robot_pose", self._robot_context(), static=True)
        present = [np.flatnonzero(robot.present()) for robot in frame.robots]
        rec.log(
            f"{root}/robot_pose",
            rr.Points2D(
                np.concatenate([robot.keypoints[p, :2] for robot, p in zip(frame.robots, present)]) if present else np.zeros((0, 2), np.float32),
                class_ids=np.repeat(np.arange(len(present)), [len(p) for p in present]),
                keypoint_ids=np.concatenate(present) if present else np.zeros(0, np.int64),
                radii=3.0,
            ),
        )

        seg = None if frame.segmentation is None else rr.SegmentationImage(frame.segmentation, opacity=0.5)
        self._log_or_clear(f"{root}/field_lines", seg)
        boundary = None
        if frame.field_boundary is not None and len(frame.field_boundary) >= 2:
            boundary = rr.LineStrips2D([np.asarray(frame.field_boundary, dtype=np.float32)], colors=_BOUNDARY_RGBA, radii=1.5)
        self._log_or_clear(f"{root}/field_boundary", boundary)

        stages = {stage: float(ms) for stage, ms in timings_ms.items()}
        stages["log"] = (time.perf_counter() - t0) * 1e3
        self._timings.append((source.index, source.stamp_ns, stages))
        if len(self._timings) >= self._timing_batch:
            self._send_timings()

    def _log_geometry(self, source: SourceFrame, root: str, dets, ids: list[int], labels: list[str]) -> None:
        """The camera's pose and intrinsics at the topic's root (the image and overlays then
        sit in its frustum) and the detections' ground positions on the field."""
        view = source.camera
        if view is not None:
            self.rec.log(root, rr.Transform3D(translation=view.translation, mat3x3=view.rotation),
                         rr.Pinhole(image_from_camera=view.K, resolution=[view.width, view.height], camera_xyz=rr.ViewCoordinates.RDF, image_plane_distance=0.5))
        on_ground = [i for i, d in enumerate(dets) if d.ground is not None]
        self.rec.log(
            f"{FIELD_ROOT}{root}/ball_goal",
            rr.Points3D(np.array([[*dets[i].ground, 0.0] for i in on_ground], dtype=np.float32).reshape(-1, 3),
                        class_ids=[ids[i] for i in on_ground], labels=[labels[i] for i in on_ground], radii=0.08),
        )

    def _send_timings(self) -> None:
        """The buffered timing rows, one column per stage (and per set of timelines: frames
        without a capture stamp are on the frame timeline only)."""
        rows, self._timings = self._timings, []
        for stamped in (True, False):
            part = [r for r in rows if (r[1] is not None) == stamped]
            for stage in dict.fromkeys(k for r in part for k in r[2]):  # first-seen order
                have = [r for r in part if stage in r[2]]
                indexes = [rr.TimeColumn("frame", sequence=[r[0] for r in have])]
                if stamped:
                    indexes.append(rr.TimeColumn("capture_time", timestamp=np.array([r[1] for r in have], dtype="datetime64[ns]")))
                self.rec.send_columns(f"{TIMING_ROOT}/{stage}", indexes=indexes, columns=rr.Scalars.columns(scalars=[r[2][stage] for r in have]))
