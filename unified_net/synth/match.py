"""Synthetic match recordings: a temporally coherent sequence of rendered frames in an MCAP file.

In: output path, duration (s), frame rate (Hz), seed, image size, league. Out: an MCAP file as a
robot records it: ROS 2 `sensor_msgs/msg/CompressedImage` (JPEG, header stamp = capture time,
frame_id "camera_optical_frame") on /camera/image_raw/compressed, its `sensor_msgs/msg/CameraInfo`
(plumb_bob: the renderer's k1, k2) on /camera/camera_info, TF on /tf (map -> base_footprint: the
observer on the field; base_footprint -> camera_link: the head, pan/tilt/roll and walking bob) and
/tf_static (camera_link -> camera_optical_frame), and per frame the ground truth as a JSON
message on /ground_truth (boxes xyxy in pixels, the identity of the ball and of each robot
(`id`, the same in every frame), robot keypoints (x, y, v) and `truncated` (the share of the
robot's projected extent beyond the image border), camera model, world positions in the map
frame, optionally the segmentation mask as a base64 index PNG), all with the frame's stamp.

The simulation is simple and deterministic in the seed: the observing robot walks towards the
ball and pans/tilts its head camera after it (with walking bob and roll); the ball rolls with
friction and bounces off the carpet edge; robots walk with a gait, chase the ball, kick it,
sometimes fall and get up again.
"""

from __future__ import annotations

import base64
import math
from dataclasses import dataclass
from pathlib import Path

import cv2
import numpy as np
from tqdm import tqdm

from unified_net.core.outputs import guard_outputs, staged
from unified_net.core.vocab import KEYPOINT_NAMES
from unified_net.io.geometry import matrix_quaternion
from unified_net.io.log_reader import split_ns
from unified_net.io.mcap_io import Ros2ImageWriter
from unified_net.synth.camera import Camera
from unified_net.synth.field import SynthError, league_spec
from unified_net.synth.objects import Ball, Humanoid, Pose, sample_ball, sample_pose, sample_robot_look, walking_pose
from unified_net.synth.render import Frame, render_frame
from unified_net.synth.world import World, sample_world

IMAGE_TOPIC = "/camera/image_raw/compressed"
CAMERA_INFO_TOPIC = "/camera/camera_info"
CAMERA_FRAME = "camera_optical_frame"
# Optical axes (x right, y down, z forward) in camera_link axes (x forward, y left, z up), as ROS lays them.
LINK_FROM_OPTICAL = np.array([[0.0, 0.0, 1.0], [-1.0, 0.0, 0.0], [0.0, -1.0, 0.0]])
GROUND_TRUTH_TOPIC = "/ground_truth"
GROUND_TRUTH_SCHEMA = "unified_net.SyntheticGroundTruth"
START_NS = 1_700_000_000_000_000_000  # capture time of frame 0 (a fixed date keeps files reproducible)
RECORD_LATENCY_NS = 6_000_000  # the recorder logs a frame this long after capture
EXPOSURE_SHARE = 0.4  # share of the frame interval the shutter is open (motion blur length)


@dataclass
class _Player:
    body: Humanoid
    base: Pose
    speed: float  # m/s when walking
    phase: float = 0.0
    state: str = "walk"  # walk, stand, kick, fallen
    timer: float = 0.0
    target: tuple[float, float] = (0.0, 0.0)
    chaser: bool = False
    kick_side: int = 0
    kicked: bool = False  # the ball left the foot during the current kick


class MatchSimulation:
    """State of a synthetic match; `step(dt)` advances it, `frame()` gives what the camera sees."""

    def __init__(self, rng: np.random.Generator, width: int, height: int, league: str = "kid"):
        self.rng = rng
        self.spec = spec = league_spec(league)
        self.world: World = sample_world(rng, league)
        self.width, self.height = width, height
        self.scale = spec.robot_height[1]
        self.limit = (spec.length / 2 + 0.3, spec.width / 2 + 0.3)
        u = rng.uniform
        self.hfov = math.radians(u(60, 85))
        self.k1 = u(-0.15, 0.0)
        self.k2 = u(-0.01, 0.01)
        self.eye = u(*spec.camera_height)
        r = spec.ball_diameter / 2
        self.ball = sample_ball(rng, np.array([u(-1.5, 1.5), u(-1.0, 1.0), r]))
        angle = u(-math.pi, math.pi)
        self.ball_velocity = np.array([math.cos(angle), math.sin(angle), 0.0]) * u(0.5, 1.5)
        # The observer starts a couple of metres from the ball, facing it.
        around = u(-math.pi, math.pi)
        self.observer = self.ball.position[:2] + 2.0 * self.scale * np.array([math.cos(around), math.sin(around)])
        self.heading = around + math.pi
        self.pan, self.tilt = 0.0, 0.4
        self.walk_phase = 0.0
        self.time = 0.0
        self.players: list[_Player] = []
        for i in range(int(rng.integers(4, 7))):
            if i < 3:  # some play near the ball, the others anywhere on the field
                a, d = u(-math.pi, math.pi), u(0.8, 3.0) * self.scale
                x, y = self.ball.position[0] + d * math.cos(a), self.ball.position[1] + d * math.sin(a)
            else:
                x, y = u(-spec.length / 2 + 0.5, spec.length / 2 - 0.5), u(-spec.width / 2 + 0.3, spec.width / 2 - 0.3)
            x, y = float(np.clip(x, -self.limit[0], self.limit[0])), float(np.clip(y, -self.limit[1], self.limit[1]))
            base = sample_pose(rng, "standing")
            body = Humanoid(sample_robot_look(rng, spec), base, x, y, u(-math.pi, math.pi), pose_name="walking")
            player = _Player(body, base, speed=u(0.2, 0.35) * self.scale / 0.95, phase=u(0, 2 * math.pi), chaser=i < 2)
            player.target = self._waypoint()
            self.players.append(player)

    def _waypoint(self) -> tuple[float, float]:
        s = self.spec
        return float(self.rng.uniform(-s.length / 2 + 0.5, s.length / 2 - 0.5)), float(self.rng.uniform(-s.width / 2 + 0.3, s.width / 2 - 0.3))

    def step(self, dt: float) -> None:
        self._step_ball(dt)
        for p in self.players:
            self._step_player(p, dt)
        self._step_observer(dt)

    def _step_ball(self, dt: float) -> None:
        v = self.ball_velocity
        speed = float(np.hypot(v[0], v[1]))
        if speed > 0:
            # Rolling resistance (constant deceleration) plus drag proportional to speed.
            new_speed = max(0.0, speed - (0.25 + 0.4 * speed) * dt)
            v *= new_speed / speed
        self.ball.position[:2] += v[:2] * dt
        edge = (self.spec.length / 2 + self.spec.border - 0.1, self.spec.width / 2 + self.spec.border - 0.1)
        for axis in (0, 1):
            if abs(self.ball.position[axis]) > edge[axis]:
                self.ball.position[axis] = math.copysign(edge[axis], self.ball.position[axis])
                v[axis] *= -0.5
        # Rolling without slipping: angular velocity = z x v / r.
        r = self.spec.ball_diameter / 2
        omega = np.array([-v[1], v[0], 0.0]) / r
        angle = float(np.linalg.norm(omega)) * dt
        if angle > 0:
            rot, _ = cv2.Rodrigues(omega / np.linalg.norm(omega) * angle)
            self.ball.orientation = rot @ self.ball.orientation

    def _step_player(self, p: _Player, dt: float) -> None:
        b = p.body
        p.timer -= dt
        if p.state == "fallen":
            if p.timer <= 0:
                p.state, p.timer = "stand", 1.0
                b.pose, b.pose_name = p.base, "standing"
            return
        if p.state in ("walk", "stand") and self.rng.random() < 0.02 * dt:
            p.state, p.timer = "fallen", float(self.rng.uniform(2.0, 4.0))
            b.pose, b.pose_name = sample_pose(self.rng, "fallen"), "fallen"
            return
        if p.state == "kick":
            progress = 1 - max(p.timer, 0) / 0.6
            pose = Pose(p.base.hip.copy(), p.base.knee.copy(), p.base.shoulder.copy(), np.full(2, 0.6), p.base.elbow.copy(), p.base.lean)
            swing = math.sin(progress * math.pi)
            pose.hip[p.kick_side] = -0.3 + 1.3 * swing if progress > 0.3 else -0.3 * progress / 0.3
            pose.knee[p.kick_side] = 0.2 + 0.6 * (1 - swing)
            b.pose, b.pose_name = pose, "kicking"
            if p.timer <= 0.25 and not p.kicked:
                self._kick(p)
                p.kicked = True
            if p.timer <= 0:
                p.state, p.timer, p.kicked = "walk", 0.0, False
            return
        if p.state == "stand" and p.timer > 0:
            b.pose, b.pose_name = p.base, "standing"
            return
        p.state = "walk"
        tx, ty = (self.ball.position[0], self.ball.position[1]) if p.chaser else p.target
        dx, dy = tx - b.x, ty - b.y
        dist = math.hypot(dx, dy)
        reach = 0.25 * self.scale + self.spec.ball_diameter / 2
        if p.chaser and dist < reach:
            p.state, p.timer, p.kick_side = "kick", 0.6, int(self.rng.integers(2))
            return
        if not p.chaser and dist < 0.3:
            p.target = self._waypoint()
        wanted = math.atan2(dy, dx)
        turn = (wanted - b.yaw + math.pi) % (2 * math.pi) - math.pi
        b.yaw += max(-1.2 * dt, min(1.2 * dt, turn))
        step = p.speed * dt * (0.4 if abs(turn) > 0.8 else 1.0)
        nx, ny = b.x + math.cos(b.yaw) * step, b.y + math.sin(b.yaw) * step
        # Keep apart from the other robots and from the observer (whose head is the camera).
        for ox, oy in [(q.body.x, q.body.y) for q in self.players if q is not p] + [tuple(self.observer)]:
            gap = math.hypot(nx - ox, ny - oy)
            if gap < 0.45 * self.scale:
                nx += (nx - ox) / max(gap, 1e-6) * 0.02
                ny += (ny - oy) / max(gap, 1e-6) * 0.02
        b.x, b.y = float(np.clip(nx, -self.limit[0], self.limit[0])), float(np.clip(ny, -self.limit[1], self.limit[1]))
        p.phase += 2 * math.pi * 1.8 * dt
        b.pose, b.pose_name = walking_pose(p.base, p.phase, 0.35), "walking"

    def _kick(self, p: _Player) -> None:
        goal_x = self.spec.length / 2 if p.body.x < self.ball.position[0] else -self.spec.length / 2
        angle = math.atan2(-self.ball.position[1], goal_x - self.ball.position[0]) + float(self.rng.normal(0, 0.35))
        speed = float(self.rng.uniform(1.2, 2.8))
        self.ball_velocity[:2] = (speed * math.cos(angle), speed * math.sin(angle))

    def _step_observer(self, dt: float) -> None:
        self.time += dt
        to_ball = self.ball.position[:2] - self.observer
        dist = float(np.hypot(*to_ball))
        wanted = math.atan2(to_ball[1], to_ball[0])
        turn = (wanted - self.heading + math.pi) % (2 * math.pi) - math.pi
        self.heading += max(-0.6 * dt, min(0.6 * dt, turn))
        if dist > 2.0 * self.scale:
            self.observer += np.array([math.cos(self.heading), math.sin(self.heading)]) * 0.25 * self.scale * dt
            self.walk_phase += 2 * math.pi * 1.8 * dt
        # The head tracks the ball through a first-order lag within its joint limits; with the
        # ball near, it also scans left and right to see the field.
        rel = (wanted - self.heading + math.pi) % (2 * math.pi) - math.pi
        scan = 0.8 * math.sin(2 * math.pi * self.time / 7.0) if dist < 2.5 * self.scale else 0.0
        pan = max(-1.4, min(1.4, rel + scan))
        tilt = max(0.12, min(0.65, math.atan2(self.eye - self.ball.position[2], max(dist, 0.1))))
        k = 1 - math.exp(-dt / 0.3)
        self.pan += k * (pan - self.pan)
        self.tilt += k * (tilt - self.tilt)

    def camera(self) -> Camera:
        bob = math.sin(2 * self.walk_phase)
        position = (float(self.observer[0]), float(self.observer[1]), self.eye + 0.008 * self.scale * bob)
        return Camera(self.width, self.height, self.hfov, position, self.heading + self.pan, self.tilt,
                      roll=0.02 * math.sin(self.walk_phase), k1=self.k1, k2=self.k2)

    def frame(self, previous: Camera | None, dt: float) -> Frame:
        cam = self.camera()
        blur = None
        if previous is not None:
            # Image motion of the centre during the exposure, from the head's angular speed.
            bx = (cam.yaw - previous.yaw) * cam.fx * EXPOSURE_SHARE
            by = (cam.pitch - previous.pitch) * cam.fx * EXPOSURE_SHARE
            blur = (math.hypot(bx, by), math.atan2(by, bx))
        return Frame(self.world, cam, [p.body for p in self.players], Ball(self.ball.position.copy(), self.ball.orientation.copy(), self.ball.base, self.ball.patch), blur)


def camera_info(cam: Camera) -> tuple[np.ndarray, list[float]]:
    """The renderer's camera -> (K in OpenCV's convention, plumb_bob D). The renderer puts pixel
    edges at integers (principal point w/2, h/2); OpenCV puts pixel centres there."""
    K = np.array([[cam.fx, 0.0, cam.cx - 0.5], [0.0, cam.fx, cam.cy - 0.5], [0.0, 0.0, 1.0]])
    return K, [cam.k1, cam.k2, 0.0, 0.0, 0.0]


def camera_transforms(cam: Camera, observer: np.ndarray, heading: float) -> list[tuple[str, str, np.ndarray, np.ndarray]]:
    """The dynamic TF of one frame: map -> base_footprint (the observer's feet, its heading) and
    base_footprint -> camera_link (the head), such that with the static camera_link ->
    camera_optical_frame the chain gives the rendered camera's pose exactly."""
    c, s = math.cos(heading), math.sin(heading)
    r_base = np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])
    t_base = np.array([observer[0], observer[1], 0.0])
    r_optical = cam.rotation.T  # columns: the optical axes in the map frame
    r_link = r_base.T @ r_optical @ LINK_FROM_OPTICAL.T
    t_link = r_base.T @ (np.asarray(cam.position) - t_base)
    return [("map", "base_footprint", t_base, matrix_quaternion(r_base)), ("base_footprint", "camera_link", t_link, matrix_quaternion(r_link))]


def ground_truth_message(frame: Frame, rendered, index: int, stamp_ns: int, include_mask: bool) -> dict:
    """The JSON ground truth of one frame (see the module docstring)."""
    robots, kp_row = [], 0
    detections = []
    for box, cls in zip(rendered.boxes.tolist(), rendered.box_classes):
        entry = {"class": cls, "box": [round(v, 2) for v in box]}
        if cls == "ball":
            entry["id"] = 0  # one ball per match
        if cls == "robot":
            entry["id"] = int(rendered.robot_index[kp_row])  # the player: the same robot in every frame
            body = frame.robots[rendered.robot_index[kp_row]]
            entry["keypoints"] = [[round(float(x), 2), round(float(y), 2), int(v)] for x, y, v in rendered.keypoints[kp_row]]
            entry["pose"] = body.pose_name
            entry["world"] = [round(body.x, 3), round(body.y, 3), round(body.yaw, 3)]
            entry["truncated"] = round(rendered.robot_truncation[kp_row], 3)
            kp_row += 1
            robots.append(entry)
        else:
            detections.append(entry)
    msg = {
        "frame": index,
        "stamp": dict(zip(("sec", "nanosec"), split_ns(stamp_ns))),
        "width": frame.camera.width, "height": frame.camera.height,
        "camera": frame.camera.to_dict(),
        "detections": detections,
        "robots": robots,
        "ball_world": None if frame.ball is None else [round(float(v), 4) for v in frame.ball.position],
        "keypoint_names": list(KEYPOINT_NAMES),
    }
    if include_mask:
        ok, png = cv2.imencode(".png", rendered.seg)
        msg["segmentation_png"] = base64.b64encode(png.tobytes()).decode()
    return msg


def recording_problem(path: Path) -> str | None:
    """None when `path` is an MCAP recording written by render_match (header library
    unified-net, a ground truth channel of GROUND_TRUTH_SCHEMA), else why it is not one:
    --overwrite replaces only such a file, never a robot's recording."""
    import struct

    from mcap.exceptions import McapError
    from mcap.reader import make_reader

    not_ours = "not a recording written by `unified-net synth --match`"
    try:
        with open(path, "rb") as f:
            reader = make_reader(f)
            header, summary = reader.get_header(), reader.get_summary()
    except (McapError, OSError, ValueError, EOFError, struct.error):  # struct.error: shorter than the MCAP magic
        return f"{not_ours} (not a complete MCAP file)"
    channels = summary.channels.values() if summary is not None else ()
    ours = header.library == "unified-net" and any(
        c.topic == GROUND_TRUTH_TOPIC and c.schema_id in summary.schemas and summary.schemas[c.schema_id].name == GROUND_TRUTH_SCHEMA for c in channels
    )
    return None if ours else f"{not_ours} (no {GROUND_TRUTH_TOPIC} channel of unified-net)"


def render_match(out_mcap: str | Path, seconds: float, fps: float, seed: int, width: int = 640, height: int = 480,
                 league: str = "kid", quality: int = 80, include_masks: bool = True, progress: bool = True, overwrite: bool = False) -> dict:
    """Simulate and record a match (see the module docstring) into a temporary file renamed to
    `out_mcap` at the end; an existing file is replaced only with `overwrite`. Returns a
    summary dict: path, frames, bytes, first/last stamp in ns."""
    if not seconds > 0:
        raise SynthError(f"seconds must be positive, got {seconds}")
    if not 0 < fps <= 120:
        raise SynthError(f"fps must lie in (0, 120], got {fps}")
    if width < 16 or height < 16:
        raise SynthError(f"image size {width}x{height} is too small (at least 16x16)")
    if not 1 <= quality <= 100:
        raise SynthError(f"JPEG quality must lie in 1..100, got {quality}")
    out = Path(out_mcap)  # its folder is made if missing, as for every other output
    rng = np.random.default_rng(seed)
    sim = MatchSimulation(rng, width, height, league)
    n = max(1, int(round(seconds * fps)))
    dt = 1.0 / fps
    previous = None
    stamps = []
    with guard_outputs({"--match": out}, overwrite=overwrite, ours=recording_problem), staged(out) as tmp, Ros2ImageWriter(tmp) as writer:
        for i in tqdm(range(n), desc="recording", unit="frame", disable=None if progress else True):
            if i:
                sim.step(dt)
            frame = sim.frame(previous, dt)
            previous = frame.camera
            rendered = render_frame(frame, rng)
            stamp = START_NS + int(round(i * 1e9 / fps))
            ok, jpeg = cv2.imencode(".jpg", rendered.image, [cv2.IMWRITE_JPEG_QUALITY, quality])
            if not ok:
                raise SynthError(f"frame {i}: JPEG encoding failed")
            if i == 0:
                writer.write_tf("/tf_static", stamp, [("camera_link", CAMERA_FRAME, np.zeros(3), matrix_quaternion(LINK_FROM_OPTICAL))], log_time_ns=stamp)
            writer.write_tf("/tf", stamp, camera_transforms(frame.camera, sim.observer, sim.heading), log_time_ns=stamp + 1_000_000)
            K, D = camera_info(frame.camera)
            writer.write_camera_info(CAMERA_INFO_TOPIC, stamp, width, height, K, D, frame_id=CAMERA_FRAME, log_time_ns=stamp + RECORD_LATENCY_NS)
            writer.write_compressed(IMAGE_TOPIC, stamp, jpeg.tobytes(), format="jpeg", frame_id=CAMERA_FRAME, log_time_ns=stamp + RECORD_LATENCY_NS)
            writer.write_json(GROUND_TRUTH_TOPIC, stamp, ground_truth_message(frame, rendered, i, stamp, include_masks), GROUND_TRUTH_SCHEMA, log_time_ns=stamp + RECORD_LATENCY_NS)
            stamps.append(stamp)
    return {"path": str(out), "frames": n, "bytes": out.stat().st_size, "first_stamp_ns": stamps[0], "last_stamp_ns": stamps[-1]}
