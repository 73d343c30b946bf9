"""The Python API: a model loaded once, run on images and recordings, results as `Frame`s.

    net = unified_net.load()                          # the shipped model (or a .pt, .safetensors, .onnx)
    frame = net.predict("frame.jpg")                  # a path or an (h, w, 3) uint8 BGR array -> Frame
    frames = net.predict([image_a, "b.png"])          # a list -> list of Frames (batched)
    for frame in net.predict_log("match.mcap"):       # a log, an image folder or a video
        print(json.dumps(frame.to_dict()))            # the line `unified-net infer --jsonl` writes

Results are in the original image's pixels (x right, y down); on a log with CameraInfo and TF,
or given a camera's pose (predict(image, camera=io.geometry.GroundCamera(...))), detections
carry ground positions in metres (see io.geometry). `unified-net infer` loads its
model with `load` and sets up the ground positions with `ground_projector`; its frames and these
are made by the same functions (runtime.infer.network_input, source_results), so
`predict_log(path)` gives the frames whose `to_dict()` are the lines of `infer path --jsonl`.
"""

from __future__ import annotations

from collections import Counter
from collections.abc import Iterator, Sequence
from pathlib import Path

import numpy as np

from unified_net.core.config import Config
from unified_net.core.preprocess import prepare
from unified_net.core.results import Frame
from unified_net.decode.parser import FrameParser
from unified_net.io.geometry import DEFAULT_GROUND_FRAMES, DEFAULT_MAX_DISTANCE, GroundCamera, GroundProjector
from unified_net.io.image_limits import decode
from unified_net.io.image_sources import ImageSource
from unified_net.model.checkpoint import CheckpointError, default_model_path
from unified_net.runtime.infer import network_input, source_results
from unified_net.runtime.runners import load_runner
from unified_net.synth.field import league_spec
from unified_net.tracking.frames import TopicTrackers

BACKENDS = ("auto", "torch", "onnx")
Image = np.ndarray | str | Path


def load(model: str | Path | None = None, backend: str = "auto", threads: int | None = None) -> Network:
    """A model file -> a Network ready to predict. model: a training checkpoint (.pt), a
    shipped model (.safetensors) or an ONNX file (.onnx); None: the shipped default model.
    backend: "auto" (ONNX Runtime for .onnx, else torch), "torch" or "onnx"; threads: CPU
    threads for the network (None: the library's default, every core). A model file that is
    missing or cannot be read is a CheckpointError (a ValueError; FileNotFoundError for a
    missing .onnx) naming it."""
    if backend not in BACKENDS:
        raise ValueError(f"backend must be one of {', '.join(BACKENDS)}, got {backend!r}")
    path = Path(model) if model is not None else default_model_path()
    if backend != "auto" and (backend == "onnx") != (path.suffix.lower() == ".onnx"):
        raise CheckpointError(f"{path}: backend {backend} needs {'an .onnx model' if backend == 'onnx' else 'a checkpoint (.pt/.safetensors)'}")
    # ONNX Runtime's workers spin only inside a call: spinning after it would take the cores
    # from the caller's own work (in infer: from the decoding and parsing threads).
    runner, cfg, _ = load_runner(path, None if backend == "auto" else backend, threads, spinning="in-run")
    return Network(runner, cfg, path)


class Network:
    """A loaded model: `runner` ((B, 3, H, W) float32 -> dict of (B, C, h, w) maps), its
    `config`, the `parser` (maps -> Frames) and `short_side`, the short side in pixels that
    images are scaled to for the network (the config's test size)."""

    def __init__(self, runner, config: Config, path: Path):
        self.runner, self.config, self.path = runner, config, path
        self.parser = FrameParser(config.tasks)
        self.short_side = config.model.input.test_short_side

    def __repr__(self) -> str:
        return f"Network({str(self.path)!r}, tasks={list(self.config.tasks)}, short_side={self.short_side})"

    def predict(self, images: Image | Sequence[Image], camera: GroundCamera | None = None, batch_size: int = 8) -> Frame | list[Frame]:
        """One image -> its Frame; a list (or tuple) of them -> a list of Frames, same order.
        An image is an (h, w, 3) uint8 BGR array (as cv2.imread gives it; (h, w) grey is taken
        too) or the path of an image file (decoded in full; its file name becomes the Frame's
        image_id). camera: where the camera that took them stands (io.geometry.GroundCamera),
        for detections' ground positions in metres; None: pixels only. Images of one network
        input size run together, at most `batch_size` per network call. A missing file is a
        FileNotFoundError; a file that is not an image, an array of another shape, an image no
        camera makes (sides over 8:1) or one of another size than `camera`'s a ValueError; each
        names the image (the path, or "image I" for the I-th array)."""
        single = isinstance(images, (np.ndarray, str, Path))
        items = [images] if single else list(images)
        prepared = []
        for i, item in enumerate(items):
            name, image = _as_image(item, i)
            try:
                prepared.append(prepare(image, short_side=self.short_side))
            except ValueError as err:
                raise ValueError(f"{name}: {err}") from None
        names = [str(item) if isinstance(item, (str, Path)) else f"image {i}" for i, item in enumerate(items)]
        ids = [Path(item).name if isinstance(item, (str, Path)) else "" for item in items]
        frames: list = [None] * len(items)
        # One network call per input size: the parser takes one size per batch.
        by_size: dict[tuple[int, int], list[int]] = {}
        for i, (_, lb) in enumerate(prepared):
            by_size.setdefault((lb.net_h, lb.net_w), []).append(i)
        for indices in by_size.values():
            for at in range(0, len(indices), batch_size):
                chunk = indices[at : at + batch_size]
                maps = self.runner(np.concatenate([prepared[i][0] for i in chunk]))
                parsed = self.parser.parse(maps, [prepared[i][1] for i in chunk], image_ids=[ids[i] for i in chunk])
                for i, frame in zip(chunk, parsed):
                    frames[i] = frame if camera is None else _located(camera, frame, names[i])
        return frames[0] if single else frames

    def predict_log(
        self,
        path: str | Path,
        topics: Sequence[str] | None = None,
        every: int = 1,
        start: float | None = None,
        end: float | None = None,
        league: str = "kid",
        ball_radius: float | None = None,
        ground_frames: Sequence[str] | None = None,
        max_distance: float | None = None,
        track: bool = True,
        track_max_age: float | None = None,
    ) -> LogFrames:
        """A recording -> an iterable of its frames' Frames, as `unified-net infer` makes them.
        path: an .mcap file, a rosbag2 folder, a .db3 bag, an image folder or a video;
        topics: image topics of a log (None: every one); every: each Nth frame of a topic;
        start / end: a window in seconds from the first frame. With the log's CameraInfo and
        TF, detections get ground positions (m): league "kid" or "adult" sets the ball's
        radius (or ball_radius, m), ground_frames the TF frames tried (default map, then
        base_footprint), max_distance (m, default 20) the farthest kept. With `track` the balls
        and robots carry track ids (and ground velocities, m/s) across frames, tracks ending
        after track_max_age seconds unseen (None: each kind's own, ball 2 s, robot 4 s;
        unified_net.tracking). A missing path is a
        FileNotFoundError, one that is no recording a ValueError (both name it)."""
        source = ImageSource(path, topics=topics, every=every, start_s=start, end_s=end, short_side=self.short_side)
        projector, notes = ground_projector(source, league, ball_radius, ground_frames, max_distance)
        trackers = TopicTrackers(track_max_age, weak=self.parser.weak) if track else None
        return LogFrames(self, source, frame_steps(projector, trackers), projector, notes, self.parser.for_tracking() if track else self.parser)


def _as_image(item, i: int) -> tuple[str, np.ndarray]:
    """A predict input -> (its name for errors, (h, w, 3) uint8 BGR array)."""
    if isinstance(item, (str, Path)):
        path = Path(item)
        if not path.is_file():
            raise FileNotFoundError(f"{path}: no such image file")
        try:
            image = decode(path.read_bytes())
        except ValueError as err:  # above the pixel limit
            raise ValueError(f"{path}: {err}") from None
        if image is None:
            raise ValueError(f"{path}: not an image file OpenCV can decode")
        return str(path), image
    name = f"image {i}"
    if not isinstance(item, np.ndarray):
        raise ValueError(f"{name}: expected an (h, w, 3) uint8 BGR array or a file path, got {type(item).__name__}")
    if item.ndim == 2:
        item = np.repeat(item[:, :, None], 3, axis=2)  # grey: the same value on the three channels
    if item.ndim != 3 or item.shape[2] != 3 or item.dtype != np.uint8:
        raise ValueError(f"{name}: expected an (h, w, 3) uint8 BGR array, got {item.dtype} of shape {item.shape}")
    return name, item


def _located(camera: GroundCamera, frame: Frame, name: str) -> Frame:
    try:
        return camera.locate(frame)
    except ValueError as err:
        raise ValueError(f"{name}: {err}") from None


def frame_steps(projector: GroundProjector | None, trackers: TopicTrackers | None):
    """What runs on each parsed frame: ground positions (the projector's locate), then tracks
    (per topic, on the ground where placed) -> a (source frame, Frame) -> Frame step, or None."""
    if projector is None and trackers is None:
        return None

    def steps(sf, frame):
        if projector is not None:
            frame = projector.locate(sf, frame)
        return frame if trackers is None else trackers(frame)

    return steps


def ground_projector(
    source: ImageSource, league: str = "kid", ball_radius: float | None = None, ground_frames: Sequence[str] | None = None, max_distance: float | None = None
) -> tuple[GroundProjector | None, list[str]]:
    """A source's CameraInfo and TF -> (a GroundProjector, or None when the source is no log
    or no topic has both; why topics stay in pixels only). Arguments as in predict_log."""
    if source.log is None:
        return None, []
    projector = GroundProjector.from_log(
        source.log, source.topics, ground_frames=ground_frames or DEFAULT_GROUND_FRAMES,
        ball_radius=league_spec(league).ball_diameter / 2 if ball_radius is None else ball_radius,
        max_distance=DEFAULT_MAX_DISTANCE if max_distance is None else max_distance,
    )  # fmt: skip
    missing = [projector.missing(t) for t in source.topics]
    return (None if all(missing) else projector), [m for m in missing if m]


class LogFrames:
    """The Frames of one recording, each read and run while iterating (iterate it once).
    `skipped` counts the frames left out by reason (undecodable images, malformed messages),
    `notes` says what else the run met (topics in pixels only, a cut-off recording, frames
    without ground positions): complete once the iteration has ended."""

    def __init__(self, net: Network, source: ImageSource, steps, projector: GroundProjector | None, geometry_notes: list[str], parser: FrameParser):
        self.net, self.source, self.steps, self.projector, self.parser = net, source, steps, projector, parser
        self.skipped: Counter[str] = Counter()
        self.geometry_notes = geometry_notes

    @property
    def topics(self) -> list[str]:
        return self.source.topics

    @property
    def notes(self) -> list[str]:
        problems = self.projector.problems.items() if self.projector is not None else ()
        return self.geometry_notes + [f"{n} frames without ground positions: {reason}" for reason, n in problems] + self.source.notes

    def __iter__(self) -> Iterator[Frame]:
        locate = self.steps
        try:
            for sf in self.source:
                if sf.image is None:
                    self.skipped[sf.error or "undecodable image"] += 1
                    continue
                try:
                    x, lb = network_input(sf, self.net.short_side)
                except ValueError as err:  # an image the network cannot take (extreme aspect ratio)
                    self.skipped[str(err)] += 1
                    continue
                yield source_results(self.parser, sf, self.net.runner(x), lb, locate)
        finally:
            self.skipped.update(self.source.skipped)
