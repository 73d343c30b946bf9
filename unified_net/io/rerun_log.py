"""Write inference results into a rerun recording (.rrd) for the rerun viewer.

In: per frame a `SourceFrame` (the camera image, its topic, index and capture stamp in
ns), the `Frame` of results in original-image pixels and stage timings in ms. Out: one
.rrd with, per camera topic T and task instance N (its name in the config: ball_goal,
robot_pose, field_lines for the shipped model), by the kind of its result:
  /T/image                    the camera's own JPEG/PNG bytes (EncodedImage) or rr.Image
  /T/N                        Detections: anchors as Points2D (class label + score)
  /T/N/boxes                  ... Boxes2D, when the head regresses box sizes
  /T/N                        RobotPoses: all robots as one Points2D: class id n = the n-th
                              robot of the frame (best first), keypoint ids (skeletons drawn)
  /T/N                        Segmentation: SegmentationImage at image resolution, class colours
  /T/N/boundary               ... the field boundary, LineStrips2D
  /T/N/...                    a plugin's result type: what its to_rerun() returns
  /timing/<stage>             Scalars in ms (decode, preprocess, network, parse, log)
and, when the log places the camera (CameraInfo + TF, see geometry; `field`, the league's FieldSpec, given):
  /T                          Transform3D (camera pose in the ground frame) + Pinhole: the
                              image and its overlays drawn in the camera's frustum
  /field/lines                the league's field lines (LineStrips3D, z = 0), static
  /field/T/N                  detections' ground positions as Points3D, class colours
  /field/T/N/tracks           the tracked ones' trails (LineStrips3D, the last TRAIL_SECONDS)
  /ball/T/speed, /distance    the tracked ball's speed (m/s) and distance from the camera (m), Scalars
timelines "frame" (index in the topic) and "capture_time" (the message's own stamp),
and a default blueprint: the camera views with the overlays beside a timing plot (and a
top-down 3D field view when there is geometry).
The timings are sent in columns of `timing_batch` frames (and the rest at close): the same
rows, for a fraction of the per-call cost.
"""

from __future__ import annotations

import errno
import os
import time
import uuid
from collections.abc import Sequence
from pathlib import Path

import numpy as np

import unified_net.io.rerun_quiet  # noqa: F401  (before rerun: see the module)

# isort: split
import rerun as rr
import rerun.blueprint as rrb

from unified_net.core.field import FieldSpec, field_lines
from unified_net.core.results import Detections, Frame, RobotPoses, Segmentation
from unified_net.core.vocab import DETECTION_CLASSES, KEYPOINT_NAMES, SEGMENTATION_CLASSES, SKELETON
from unified_net.io.colors import BOUNDARY_COLOR, POSE_COLOR, SEGMENTATION_COLORS, detection_color
from unified_net.io.image_sources import SourceFrame

APPLICATION_ID = "unified-net"
TIMING_ROOT = "/timing"
BALL_ROOT = "/ball"
TRAIL_SECONDS = 2.0  # how much of a track's past the top-down view draws
MIN_FREE = 1 << 20  # bytes a disk must have free before a recording is started on it
FLUSH_TIMEOUT_S = 120.0  # seconds close() waits for the file writer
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
        ball = rrb.TimeSeriesView(origin=BALL_ROOT, name="ball: speed (m/s), distance (m)")
        layout = rrb.Horizontal(camera, rrb.Vertical(top, ball, timing, row_shares=[3, 1, 1]), column_shares=[1, 1])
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
    the file; everything logged before close is in it. `sinks` (rerun's GrpcServerSink,
    GrpcSink, ...) stream the same recording live, beside the file or (path None) instead."""

    def __init__(self, path: str | Path | None, topics: Sequence[str] = (), application_id: str = APPLICATION_ID, timing_batch: int = 30, field: FieldSpec | None = None,
                 sinks: Sequence[object] = ()):
        self.path = None if path is None else Path(path)
        self.topics: list[str] = list(topics)
        self.field = field
        # rerun's file writer can stall `save` for good when its first write finds the disk full
        # (rerun 0.41): a disk with less than MIN_FREE free is refused before it starts.
        st = os.statvfs(self.path.parent) if self.path is not None else None  # a live stream only: no file
        if st is not None and st.f_bavail * st.f_frsize < MIN_FREE:
            raise OSError(errno.ENOSPC, "No space left on device", str(self.path))
        self.rec = rr.RecordingStream(application_id, recording_id=str(uuid.uuid4()))
        if sinks:
            self.rec.set_sinks(*([rr.FileSink(self.path)] if self.path is not None else []), *sinks, default_blueprint=blueprint(self.topics, self.field))
        else:
            self.rec.save(self.path, default_blueprint=blueprint(self.topics, self.field))
        if self.field is not None:
            self.rec.log(f"{FIELD_ROOT}/lines", rr.LineStrips3D(field_strips(self.field), colors=FIELD_LINE_COLOR, radii=0.025), static=True)
        self._classes: dict[str, int] = {c: i for i, c in enumerate(DETECTION_CLASSES)}
        self._initialised: set[str] = set()
        self._contexts: dict[str, str] = {}  # overlay entity -> the kind of legend logged there
        self._drawn: dict[str, set[str]] = {}  # topic root -> the task entities of its last frame
        self._pose_vocab: dict[str, tuple] = {}  # pose entity -> (keypoint names, skeleton) of its task
        self._robot_classes = ROBOT_CLASSES
        self._shown: set[str] = set()  # optional overlay entities that hold something
        self._timing_batch = max(1, int(timing_batch))
        self._timings: list[tuple[int, int | None, dict[str, float]]] = []  # (frame, stamp ns, ms per stage)
        self._trails: dict[str, dict[tuple[str, int], list[tuple[float, float, float]]]] = {}  # field path -> (class, track) -> (t, x, y)
        self._closed = False
        for topic in self.topics:
            self._init_topic(topic, topic_root(topic))

    def __enter__(self) -> RerunLogger:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def close(self) -> None:
        if not self._closed:
            self._closed = True
            self._send_timings()
            self.rec.flush(timeout_sec=FLUSH_TIMEOUT_S)  # not rerun's default of forever: its writer thread may have died
            self.rec.disconnect()

    def _class_context(self) -> rr.AnnotationContext:
        return rr.AnnotationContext([rr.AnnotationInfo(i, c, detection_color(c)) for c, i in self._classes.items()])

    def _init_topic(self, topic: str, root: str) -> None:
        self._initialised.add(topic)
        if topic not in self.topics:
            self.topics.append(topic)
            self.rec.send_blueprint(blueprint(self.topics, self.field))

    def _context(self, path: str, kind: str) -> None:
        """The legend of an overlay entity, logged (static) the first time it is drawn; detection
        and pose legends are shared, so a grown legend is sent to every entity of its kind."""
        if path in self._contexts:
            return
        self._contexts[path] = kind
        self.rec.log(path, self._legend(kind, path), static=True)

    def _legend(self, kind: str, path: str) -> rr.AnnotationContext:
        if kind == "detections":
            return self._class_context()
        if kind == "poses":
            return self._robot_context(*self._pose_vocab[path])
        return rr.AnnotationContext([rr.AnnotationInfo(i, name, SEGMENTATION_COLORS.get(name, (128, 128, 128, 255))) for i, name in enumerate(SEGMENTATION_CLASSES)])

    def _resend(self, kind: str) -> None:
        for path, k in self._contexts.items():
            if k == kind:
                self.rec.log(path, self._legend(kind, path), static=True)

    def _robot_context(self, names: Sequence[str], skeleton: Sequence[tuple[int, int]]) -> rr.AnnotationContext:
        """One class per robot rank: the viewer connects keypoints of the same class id, so
        every robot of the one entity gets its own skeleton (the task's keypoints and limbs)."""
        keypoints = [rr.AnnotationInfo(k, name) for k, name in enumerate(names)]
        return rr.AnnotationContext(
            [rr.ClassDescription(info=rr.AnnotationInfo(n, f"robot {n}", POSE_COLOR), keypoint_annotations=keypoints, keypoint_connections=list(skeleton)) for n in range(self._robot_classes)]
        )

    def _class_id(self, cls: str) -> int:
        if cls not in self._classes:  # a task trained on extra classes: extend the legend
            self._classes[cls] = len(self._classes)
            self._resend("detections")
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
        """One frame: its image, each task's result under the task's name and the stage timings
        (plus this logging's own)."""
        t0 = time.perf_counter()
        root = topic_root(source.topic)
        if source.topic not in self._initialised:
            self._init_topic(source.topic, root)
        rec = self.rec
        rec.set_time("frame", sequence=source.index)
        self._now = source.stamp_ns / 1e9 if source.stamp_ns is not None else source.index / 30.0  # seconds, for the trails
        self._camera_xy = None if source.camera is None else tuple(np.asarray(source.camera.translation, np.float64)[:2])
        if source.stamp_ns is not None and source.wall_clock:
            rec.set_time("capture_time", timestamp=np.datetime64(int(source.stamp_ns), "ns"))
        elif source.stamp_ns is not None:  # a video: its position, not a date in 1970
            rec.set_time("video_time", duration=source.stamp_ns / 1e9)

        if source.encoded is not None and source.media_type is not None:
            rec.log(f"{root}/image", rr.EncodedImage(contents=source.encoded, media_type=source.media_type))
        else:
            rec.log(f"{root}/image", rr.Image(source.image, color_model="BGR"))
        if self.field is not None and source.camera is not None:
            view = source.camera  # the image and its overlays then sit in the camera's frustum
            rec.log(root, rr.Transform3D(translation=view.translation, mat3x3=view.rotation),
                    rr.Pinhole(image_from_camera=view.K, resolution=[view.width, view.height], camera_xyz=rr.ViewCoordinates.RDF, image_plane_distance=0.5))

        drawn = set()
        for name, result in frame.results.items():
            path = f"{root}/{rr.escape_entity_path_part(name)}"
            drawn.add(path)
            if isinstance(result, Detections):
                self._log_detections(path, result.items)
            elif isinstance(result, RobotPoses):
                self._log_poses(path, result)
            elif isinstance(result, Segmentation):
                self._log_segmentation(path, result)
            elif hasattr(result, "to_rerun"):  # a plugin's own type draws itself: [(sub-path, archetype), ...]
                for sub, archetype in result.to_rerun():
                    rec.log(f"{path}/{sub}" if sub else path, archetype)
        for path in self._drawn.get(root, set()) - drawn:  # a task without a result in this frame: its overlays go
            rec.log(path, rr.Clear(recursive=True))
            self._shown = {p for p in self._shown if p != path and not p.startswith(path + "/")}
        self._drawn[root] = drawn

        stages = {stage: float(ms) for stage, ms in timings_ms.items()}
        stages["log"] = (time.perf_counter() - t0) * 1e3
        self._timings.append((source.index, source.stamp_ns if source.wall_clock else None, stages))  # a video's position: the frame timeline
        if len(self._timings) >= self._timing_batch:
            self._send_timings()

    def _log_detections(self, path: str, dets) -> None:
        """Anchors as Points2D at `path`, boxes at `path`/boxes, ground positions at /field`path`."""
        self._context(path, "detections")
        ids = [self._class_id(d.cls) for d in dets]
        labels = [f"{d.cls} {d.score:.2f}" for d in dets]
        self.rec.log(path, rr.Points2D(np.array([[d.x, d.y] for d in dets], dtype=np.float32).reshape(-1, 2), class_ids=ids, labels=labels, radii=4.0))
        boxed = [i for i, d in enumerate(dets) if d.box is not None]
        boxes = None
        if boxed:
            boxes = rr.Boxes2D(array=np.array([dets[i].box for i in boxed], dtype=np.float32), array_format=rr.Box2DFormat.XYXY, class_ids=[ids[i] for i in boxed], labels=[labels[i] for i in boxed])
        self._log_or_clear(f"{path}/boxes", boxes)
        if self.field is not None:
            self._context(f"{FIELD_ROOT}{path}", "detections")
            on_ground = [i for i, d in enumerate(dets) if d.ground is not None]
            points = np.array([[*dets[i].ground, 0.0] for i in on_ground], dtype=np.float32).reshape(-1, 3)
            self.rec.log(f"{FIELD_ROOT}{path}", rr.Points3D(points, class_ids=[ids[i] for i in on_ground], labels=[labels[i] for i in on_ground], radii=0.08))
            self._log_trails(f"{FIELD_ROOT}{path}", [dets[i] for i in on_ground])

    def _log_trails(self, path: str, dets) -> None:
        """The tracked detections' last TRAIL_SECONDS on the ground as one strip per track (the
        tracks seen in this frame), in class colours; the ball's speed and camera distance."""
        now = self._now
        trails = self._trails.setdefault(path, {})
        seen = set()
        for d in dets:
            if d.track_id is None:
                continue
            key = (d.cls, d.track_id)
            seen.add(key)
            trail = trails.setdefault(key, [])
            trail.append((now, *d.ground))
            del trail[: next((i for i, p in enumerate(trail) if now - p[0] <= TRAIL_SECONDS), len(trail))]
            if d.cls == "ball":
                ball = f"{BALL_ROOT}{path[len(FIELD_ROOT):]}/{d.track_id}"
                if d.velocity is not None:
                    self.rec.log(f"{ball}/speed", rr.Scalars(float(np.hypot(*d.velocity))))
                if self._camera_xy is not None:
                    self.rec.log(f"{ball}/distance", rr.Scalars(float(np.hypot(d.ground[0] - self._camera_xy[0], d.ground[1] - self._camera_xy[1]))))
        for key in [k for k in trails if k not in seen and now - trails[k][-1][0] > TRAIL_SECONDS]:
            del trails[key]  # long gone: no trail to keep
        drawn = sorted((k for k in seen if len(trails[k]) > 1), key=str)
        strips = [np.array([[x, y, 0.01] for _, x, y in trails[k]], np.float32) for k in drawn]
        colors = [detection_color(cls) for cls, _ in drawn]
        self._log_or_clear(f"{path}/tracks", rr.LineStrips3D(strips, colors=colors, radii=0.02) if strips else None)

    def _log_poses(self, path: str, result: RobotPoses) -> None:
        """All robots as one Points2D: class id n = the n-th robot of the frame, keypoint ids."""
        robots = result.robots
        if path not in self._pose_vocab:  # the legend's names and limbs: the task's (a frame without robots: the default vocabulary's)
            self._pose_vocab[path] = (robots[0].names if robots else KEYPOINT_NAMES, result.skeleton or SKELETON)
        self._context(path, "poses")
        if len(robots) > self._robot_classes:  # more robots than the legend has skeletons
            self._robot_classes = len(robots)
            self._resend("poses")
        present = [np.flatnonzero(robot.present()) for robot in robots]
        self.rec.log(
            path,
            rr.Points2D(
                np.concatenate([robot.keypoints[p, :2] for robot, p in zip(robots, present)]) if present else np.zeros((0, 2), np.float32),
                class_ids=np.repeat(np.arange(len(present)), [len(p) for p in present]),
                keypoint_ids=np.concatenate(present) if present else np.zeros(0, np.int64),
                radii=3.0,
            ),
        )

    def _log_segmentation(self, path: str, result: Segmentation) -> None:
        """The label map at `path` (SegmentationImage), the field boundary at `path`/boundary."""
        self._context(path, "segmentation")
        self._log_or_clear(path, rr.SegmentationImage(result.labels, opacity=0.5))
        boundary = None
        if result.boundary is not None and len(result.boundary) >= 2:
            boundary = rr.LineStrips2D([np.asarray(result.boundary, dtype=np.float32)], colors=_BOUNDARY_RGBA, radii=1.5)
        self._log_or_clear(f"{path}/boundary", boundary)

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
