"""Camera geometry from a log: CameraInfo + TF -> where detections are on the ground.

In: decoded sensor_msgs/CameraInfo and tf2_msgs/TFMessage messages (from any log reader), and
per frame the image topic, its frame_id and capture stamp (ns) and the parser's detections in
result pixels (pixel edges at integers, as COCO boxes). Out: per detection `ground` (x, y) in
metres in the ground frame (the field frame `map` when TF reaches it, else `base_footprint`),
the ball's centre ray meeting the plane z = ball radius and goal-post / robot anchors z = 0;
and the camera's pose and intrinsics for the 3D view (`CameraView`).
"""

from __future__ import annotations

import bisect
from collections import Counter, defaultdict
from collections.abc import Sequence
from dataclasses import dataclass, replace

import cv2
import numpy as np

from unified_net.io.log_reader import CAMERA_INFO, TF_MESSAGE, LogReader, camera_info_topic, field, header_stamp_ns

DEFAULT_GROUND_FRAMES = ("map", "base_footprint")
DEFAULT_MAX_DISTANCE = 20.0  # m: beyond this a one-pixel error moves a point by more than a metre
TF_TOLERANCE_NS = 100_000_000  # a stamp this close outside the TF record still takes its nearest transform
_DISTORTION_MODELS = ("plumb_bob", "rational_polynomial", "equidistant")


class GeometryError(ValueError):
    """A CameraInfo or TF message that cannot be used; the message says which and why."""


@dataclass(frozen=True)
class CameraModel:
    """Intrinsics of sensor_msgs/CameraInfo: K (3, 3) with OpenCV's pixel convention (pixel
    centres at integers), distortion model and coefficients, image size."""

    width: int
    height: int
    K: np.ndarray
    D: np.ndarray
    model: str
    frame_id: str = ""

    @classmethod
    def from_msg(cls, msg) -> CameraModel:
        K = np.asarray(field(msg, "k"), dtype=np.float64).reshape(3, 3)
        D = np.asarray(field(msg, "d"), dtype=np.float64).ravel()
        model = str(field(msg, "distortion_model")) or "plumb_bob"
        if model not in _DISTORTION_MODELS:
            raise GeometryError(f"distortion model {model!r} is not supported ({', '.join(_DISTORTION_MODELS)})")
        if not (K[0, 0] > 0 and K[1, 1] > 0):
            raise GeometryError(f"CameraInfo without intrinsics (fx {K[0, 0]}, fy {K[1, 1]})")
        return cls(int(field(msg, "width")), int(field(msg, "height")), K, D, model, str(field(field(msg, "header"), "frame_id")))

    def rays(self, uv: np.ndarray) -> np.ndarray:
        """(N, 2) result pixels -> (N, 3) undistorted ray directions in the optical frame
        (x right, y down, z forward; z = 1)."""
        pts = (np.asarray(uv, dtype=np.float64).reshape(-1, 1, 2) - 0.5)  # result pixels have edges at integers
        if len(pts) == 0:
            return np.zeros((0, 3))
        # More iterations than the default 5, which stop short of the solution at the image edges.
        criteria = (cv2.TERM_CRITERIA_COUNT | cv2.TERM_CRITERIA_EPS, 100, 1e-12)
        if self.model == "equidistant":
            xy = cv2.fisheye.undistortPoints(pts, self.K, self.D[:4], criteria=criteria)
        elif not self.D.any():
            xy = (pts - self.K[:2, 2]) / np.diag(self.K)[:2]
        else:
            xy = cv2.undistortPoints(pts, self.K, self.D, criteria=criteria)
        xy = xy.reshape(-1, 2)
        return np.column_stack([xy, np.ones(len(xy))])


def quaternion_matrix(q: Sequence[float]) -> np.ndarray:
    """(x, y, z, w) -> (3, 3) rotation matrix (normalised first; scipy.spatial.transform)."""
    from scipy.spatial.transform import Rotation  # scipy: on the first transform, not at import

    return Rotation.from_quat(np.asarray(q, dtype=np.float64)).as_matrix()


def matrix_quaternion(m: np.ndarray) -> np.ndarray:
    """(3, 3) rotation matrix -> quaternion (x, y, z, w) with w >= 0."""
    from scipy.spatial.transform import Rotation

    return Rotation.from_matrix(np.asarray(m, dtype=np.float64)).as_quat(canonical=True)


def _slerp(q0: np.ndarray, q1: np.ndarray, a: float) -> np.ndarray:
    """The rotation a of the way from q0 to q1 (0 <= a <= 1) the shorter way round, (x, y, z, w)."""
    from scipy.spatial.transform import Rotation, Slerp

    return Slerp([0.0, 1.0], Rotation.from_quat(np.stack([q0, q1])))(a).as_quat()


def _matrix(t: np.ndarray, q: np.ndarray) -> np.ndarray:
    m = np.eye(4)
    m[:3, :3] = quaternion_matrix(q)
    m[:3, 3] = t
    return m


class TfBuffer:
    """TF edges parent -> child over time. `lookup(target, source, stamp)` gives the (4, 4)
    transform of source coordinates into target coordinates, composed over any number of
    edges through the tree, each dynamic edge interpolated at the stamp (translation linear,
    rotation slerp), static edges as they are; None when the frames are not connected or a
    dynamic edge has no transform within TF_TOLERANCE_NS of the stamp."""

    def __init__(self) -> None:
        self.parent: dict[str, str] = {}
        self.static: dict[str, np.ndarray] = {}
        self._stamps: dict[str, list[int]] = defaultdict(list)
        self._values: dict[str, list[tuple[np.ndarray, np.ndarray]]] = defaultdict(list)

    def add(self, msg, static: bool = False) -> None:
        """One TFMessage; `static` for /tf_static (valid at every time)."""
        for tr in field(msg, "transforms"):
            parent, child = str(field(field(tr, "header"), "frame_id")).lstrip("/"), str(field(tr, "child_frame_id")).lstrip("/")
            tf = field(tr, "transform")
            t = np.array([float(field(field(tf, "translation"), k)) for k in "xyz"])
            q = np.array([float(field(field(tf, "rotation"), k)) for k in "xyzw"])
            if not (np.isfinite(t).all() and np.isfinite(q).all() and np.linalg.norm(q) > 0):
                continue
            self.parent[child] = parent
            if static:
                self.static[child] = _matrix(t, q)
                continue
            stamp = header_stamp_ns(tr)
            i = bisect.bisect(self._stamps[child], stamp)
            self._stamps[child].insert(i, stamp)
            self._values[child].insert(i, (t, q / np.linalg.norm(q)))

    def _edge(self, child: str, stamp: int) -> np.ndarray | None:
        """Transform child -> parent at the stamp."""
        if child in self.static:
            return self.static[child]
        stamps, values = self._stamps[child], self._values[child]
        if not stamps:
            return None
        i = bisect.bisect_left(stamps, stamp)
        if i < len(stamps) and stamps[i] == stamp:
            return _matrix(*values[i])
        if i == 0 or i == len(stamps):
            j = 0 if i == 0 else len(stamps) - 1
            return _matrix(*values[j]) if abs(stamps[j] - stamp) <= TF_TOLERANCE_NS else None
        a = (stamp - stamps[i - 1]) / (stamps[i] - stamps[i - 1])
        (t0, q0), (t1, q1) = values[i - 1], values[i]
        return _matrix(t0 + a * (t1 - t0), _slerp(q0, q1, a))

    def _chain(self, frame: str) -> list[str]:
        chain = [frame]
        while chain[-1] in self.parent and len(chain) < 100:  # a cycle in bad TF data ends here
            chain.append(self.parent[chain[-1]])
        return chain

    def connected(self, a: str, b: str) -> bool:
        return bool(set(self._chain(a)) & set(self._chain(b)))

    def lookup(self, target: str, source: str, stamp: int) -> np.ndarray | None:
        up_source, up_target = self._chain(source), self._chain(target)
        common = next((f for f in up_source if f in up_target), None)
        if common is None:
            return None

        def to_common(chain: list[str]) -> np.ndarray | None:
            m = np.eye(4)
            for child in chain[: chain.index(common)]:
                edge = self._edge(child, stamp)
                if edge is None:
                    return None
                m = edge @ m
            return m

        a, b = to_common(up_source), to_common(up_target)
        return None if a is None or b is None else np.linalg.inv(b) @ a


@dataclass(frozen=True)
class CameraView:
    """What the 3D view needs of one frame: intrinsics in result pixels (pixel edges at
    integers), image size, the camera's pose in the ground frame (rotation (3, 3) of optical
    axes into ground axes, translation (3,) m) and the ground frame's name."""

    K: np.ndarray
    width: int
    height: int
    rotation: np.ndarray
    translation: np.ndarray
    ground_frame: str


class GroundProjector:
    """Ground positions for the frames of a log. cameras: image topic -> [(stamp ns,
    CameraModel)] in time order; tf: the log's TF. ground_frames: tried in order, the first
    the camera's frame connects to is used. ball_radius (m): height of the ball's centre;
    max_distance (m): ground points farther from the camera are dropped."""

    def __init__(self, cameras: dict[str, list[tuple[int, CameraModel]]], tf: TfBuffer, ground_frames: Sequence[str] = DEFAULT_GROUND_FRAMES,
                 ball_radius: float = 0.075, max_distance: float = DEFAULT_MAX_DISTANCE, problems: Counter | None = None):
        self.cameras, self.tf = cameras, tf
        self.ground_frames = tuple(ground_frames)
        self.ball_radius, self.max_distance = float(ball_radius), float(max_distance)
        self.problems: Counter[str] = problems if problems is not None else Counter()  # reason -> frames without ground positions

    @classmethod
    def from_log(cls, reader: LogReader, image_topics: Sequence[str], **kwargs) -> GroundProjector:
        """Read every CameraInfo and TF message of the log (one pass over their topics). The
        CameraInfo topics are matched to the image topics after the pass: a log without a
        summary (cut off mid-write) names its channels only as they are read."""
        by_info: dict[str, list[tuple[int, CameraModel]]] = defaultdict(list)
        tf, problems = TfBuffer(), Counter()
        for topic, msgtype, _, msg in reader.geometry():
            try:
                if msgtype == TF_MESSAGE:
                    tf.add(msg, static=topic.rstrip("/").endswith("tf_static"))
                elif msgtype == CAMERA_INFO:
                    by_info[topic].append((header_stamp_ns(msg), CameraModel.from_msg(msg)))
            except GeometryError as e:
                problems[f"{topic}: {e}"] += 1
            except (AttributeError, KeyError, TypeError, ValueError) as e:
                problems[f"{topic}: malformed {msgtype} ({type(e).__name__})"] += 1
        image_topics = list(image_topics) or reader.image_topics()  # those of a cut-off log are known now
        cameras = {t: sorted(by_info[info], key=lambda e: e[0]) for t in image_topics if (info := camera_info_topic(t, reader.channels)) in by_info}
        for reason, n in reader.geometry_skipped.items():
            problems[reason] += n
        return cls(dict(cameras), tf, problems=problems, **kwargs)

    def camera(self, topic: str, stamp: int) -> CameraModel | None:
        """The CameraInfo in force at the stamp (the latest before it, else the first)."""
        entries = self.cameras.get(topic)
        if not entries:
            return None
        i = bisect.bisect_right([s for s, _ in entries], stamp)
        return entries[max(0, i - 1)][1]

    def missing(self, topic: str) -> str | None:
        """Why frames of this topic get no ground positions at all, or None."""
        if not self.cameras.get(topic):
            return f"{topic}: pixels only: no CameraInfo for this camera"
        frame = self.cameras[topic][0][1].frame_id
        if not self.tf.parent:
            return f"{topic}: pixels only: no TF in the log"
        if not any(self.tf.connected(frame, g) for g in self.ground_frames):
            return f"{topic}: pixels only: no TF from the camera frame {frame!r} to {' or '.join(self.ground_frames)}"
        return None

    def view(self, topic: str, frame_id: str, stamp: int) -> CameraView | None:
        cam = self.camera(topic, stamp)
        if cam is None:
            return None
        source = (frame_id or cam.frame_id).lstrip("/")
        for ground in self.ground_frames:
            if not self.tf.connected(source, ground):
                continue
            m = self.tf.lookup(ground, source, stamp)
            if m is None:
                self.problems[f"{topic}: no TF at the frame's stamp"] += 1
                return None
            K = cam.K.copy()
            K[:2, 2] += 0.5  # to result pixels (edges at integers)
            return CameraView(K, cam.width, cam.height, m[:3, :3], m[:3, 3], ground)
        return None

    def ground_points(self, topic: str, frame_id: str, stamp: int, uv: np.ndarray, heights: np.ndarray) -> tuple[np.ndarray, np.ndarray, CameraView | None]:
        """(N, 2) result pixels and (N,) plane heights (m) -> ((N, 2) ground x, y in metres,
        (N,) bool valid, the frame's CameraView or None)."""
        n = len(uv)
        view = self.view(topic, frame_id, stamp)
        if view is None or n == 0:
            return np.zeros((n, 2)), np.zeros(n, bool), view
        xy, valid = ground_positions(self.camera(topic, stamp), view.rotation, view.translation, uv, heights, self.max_distance)
        return xy, valid, view

    def locate(self, source, frame):
        """SourceFrame + results Frame -> the Frame with `ground` on each detection that meets
        the ground and `ground_frame` set; the CameraView goes to `source.camera`."""
        if source.stamp_ns is None:
            return frame
        frame_id = source.message.frame_id if source.message is not None else ""
        dets, uv, heights = detection_points(frame, self.ball_radius)
        xy, valid, view = self.ground_points(source.topic, frame_id, source.stamp_ns, uv, heights)
        source.camera = view
        if view is None:
            return frame
        return with_ground(frame, dets, xy, valid, view.ground_frame)


def ground_positions(cam: CameraModel, rotation: np.ndarray, translation: np.ndarray, uv: np.ndarray, heights: np.ndarray, max_distance: float) -> tuple[np.ndarray, np.ndarray]:
    """Where pixels meet horizontal planes: (N, 2) result pixels of a camera with intrinsics
    `cam`, posed in a ground frame by rotation (3, 3: optical axes into ground axes) and
    translation (3,) m, and (N,) plane heights (m) -> ((N, 2) ground x, y in metres, (N,) bool
    valid: in front of the camera and at most max_distance m from it)."""
    d = cam.rays(uv) @ np.asarray(rotation, np.float64).T  # ray directions in ground axes
    origin = np.asarray(translation, np.float64)
    with np.errstate(divide="ignore", invalid="ignore"):  # rays parallel to the plane: s = inf, dropped below
        s = (np.asarray(heights, np.float64) - origin[2]) / d[:, 2]
        points = origin + s[:, None] * d
    # In front of the camera (the optical z of every ray is 1, so s > 0) and not too far.
    valid = np.isfinite(s) & (s > 0) & (np.hypot(points[:, 0] - origin[0], points[:, 1] - origin[1]) <= max_distance)
    return points[:, :2], valid


def detection_points(frame, ball_radius: float) -> tuple[tuple, np.ndarray, np.ndarray]:
    """A Frame -> (its detections, (N, 2) their anchors in result pixels, (N,) the height in m
    of the plane each stands on: the ball's centre at ball_radius, goal posts and robots at 0)."""
    dets = frame.detections
    uv = np.array([[d.x, d.y] for d in dets], dtype=np.float64).reshape(-1, 2)
    return dets, uv, np.array([ball_radius if d.cls == "ball" else 0.0 for d in dets])


def with_ground(frame, dets: tuple, xy: np.ndarray, valid: np.ndarray, ground_frame: str):
    """The Frame with `ground` (x, y) set on each of `dets` where valid (None elsewhere) and
    `ground_frame` set."""
    located = {id(d): replace(d, ground=(float(x), float(y)) if ok else None) for d, (x, y), ok in zip(dets, xy, valid)}
    return frame.with_detections(lambda items: tuple(located[id(d)] for d in items), ground_frame=ground_frame)


@dataclass(frozen=True)
class GroundCamera:
    """A camera placed without a log, for ground positions of single images: its intrinsics
    (a CameraModel: image size, K with OpenCV's pixel convention, distortion), its pose in the
    ground frame (rotation (3, 3) of optical axes into ground axes, translation (3,) m: the
    camera's position, z its height above the ground), the ground frame's name, the ball's
    radius (m) and the farthest ground position kept (m)."""

    model: CameraModel
    rotation: np.ndarray
    translation: np.ndarray
    ground_frame: str = "base_footprint"
    ball_radius: float = 0.075
    max_distance: float = DEFAULT_MAX_DISTANCE

    def locate(self, frame):
        """A results Frame of an image of this camera -> the Frame with `ground` on each
        detection that meets the ground and `ground_frame` set. GeometryError when the
        image's size is not the camera's."""
        if (frame.width, frame.height) != (self.model.width, self.model.height):
            raise GeometryError(f"image of {frame.width}x{frame.height} for a camera of {self.model.width}x{self.model.height}")
        dets, uv, heights = detection_points(frame, self.ball_radius)
        xy, valid = ground_positions(self.model, self.rotation, self.translation, uv, heights, self.max_distance)
        return with_ground(frame, dets, xy, valid, self.ground_frame)
