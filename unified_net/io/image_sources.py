"""Camera frames from a robot log (an MCAP file, a rosbag2 folder or a .db3 bag: see
log_reader), a folder of images or a video file, one shape.

In: a path (+ topic choice, every-Nth, a time window in seconds from the start). Out:
`SourceFrame`s with the decoded (h, w, 3) uint8 BGR image (None when it could not be
decoded, with the reason), capture stamp and log time in integer nanoseconds (None where
the source has none), and the original encoded bytes + media type when the source was
compressed (so that outputs can keep the camera's own JPEG instead of re-encoding).
"""

from __future__ import annotations

import re
import time
from collections import Counter
from collections.abc import Iterator, Sequence
from dataclasses import dataclass
from pathlib import Path

import cv2
import numpy as np

from unified_net.core.preprocess import fit_scale
from unified_net.io.image_limits import IMAGE_SUFFIXES, check_pixels, decode_reduced
from unified_net.io.log_files import is_log, not_regular, open_log
from unified_net.io.log_reader import LOG_SUFFIXES, ImageMessage, LogReader

VIDEO_SUFFIXES = {".mp4", ".avi", ".mkv", ".mov", ".webm", ".m4v", ".mpg", ".mpeg"}
DEFAULT_TOPIC = "camera"  # topic name of frames from a folder or a video

# ROS encodings (sensor_msgs/image_encodings) -> (channels per pixel, conversion to BGR).
# Bayer: OpenCV 5 names the pattern by its first row, as ROS does.
_RAW_ENCODINGS: dict[str, tuple[int, int | None]] = {
    "bgr8": (3, None),
    "rgb8": (3, cv2.COLOR_RGB2BGR),
    "bgra8": (4, cv2.COLOR_BGRA2BGR),
    "rgba8": (4, cv2.COLOR_RGBA2BGR),
    "mono8": (1, cv2.COLOR_GRAY2BGR),
    "8uc1": (1, cv2.COLOR_GRAY2BGR),
    "8uc3": (3, None),
    "bayer_rggb8": (1, cv2.COLOR_BayerRGGB2BGR),
    "bayer_bggr8": (1, cv2.COLOR_BayerBGGR2BGR),
    "bayer_gbrg8": (1, cv2.COLOR_BayerGBRG2BGR),
    "bayer_grbg8": (1, cv2.COLOR_BayerGRBG2BGR),
    "yuv422": (2, cv2.COLOR_YUV2BGR_UYVY),  # ROS "yuv422" is UYVY byte order
    "uyvy": (2, cv2.COLOR_YUV2BGR_UYVY),
    "yuv422_yuy2": (2, cv2.COLOR_YUV2BGR_YUYV),
    "yuyv": (2, cv2.COLOR_YUV2BGR_YUYV),
}


class ImageSourceError(ValueError):
    """The input cannot be read as an image source; the message names the path."""


def raw_to_bgr(data: bytes, width: int, height: int, encoding: str, step: int = 0) -> np.ndarray:
    """Raw pixel rows (each `step` bytes, >= width * channels) -> (height, width, 3) uint8 BGR.
    Raises ValueError for an unknown encoding, too little data or more pixels than the limit."""
    key = encoding.lower()
    if key not in _RAW_ENCODINGS:
        raise ValueError(f"unsupported raw encoding {encoding!r} (supported: {', '.join(sorted(_RAW_ENCODINGS))})")
    channels, code = _RAW_ENCODINGS[key]
    row = width * channels
    step = step or row
    if width <= 0 or height <= 0 or step < row:
        raise ValueError(f"bad raw image layout {width}x{height}, step {step} for {encoding}")
    check_pixels((width, height))  # ImageTooLarge: the BGR copy would be 3 bytes per pixel more
    if len(data) < step * height:
        raise ValueError(f"raw {encoding} image {width}x{height} needs {step * height} bytes, got {len(data)}")
    rows = np.frombuffer(data, dtype=np.uint8, count=step * height).reshape(height, step)[:, :row]
    pixels = rows.reshape(height, width, channels) if channels > 1 else rows
    if code is None:
        return np.ascontiguousarray(pixels)
    return cv2.cvtColor(np.ascontiguousarray(pixels), code)


def media_type_of(data: bytes, format_hint: str = "") -> str | None:
    """Encoded bytes -> "image/jpeg" / "image/png" (by magic bytes, then by the hint), or None."""
    if data[:3] == b"\xff\xd8\xff":
        return "image/jpeg"
    if data[:8] == b"\x89PNG\r\n\x1a\n":
        return "image/png"
    hint = format_hint.lower()
    if "jpeg" in hint or "jpg" in hint:
        return "image/jpeg"
    if "png" in hint:
        return "image/png"
    return None


def decode_into(frame: SourceFrame, data: bytes, short_side: int | None) -> None:
    """Decode `data` into frame.image; with a network short side, a JPEG that letterboxing
    would shrink by 2x or more is decoded at 1/2, 1/4 or 1/8 (frame.reduction) and
    frame.original_hw keeps its size. ImageTooLarge (a ValueError) above the pixel limit."""
    fit = None if short_side is None else (lambda h, w: fit_scale(h, w, short_side))
    frame.image, frame.reduction, size = decode_reduced(data, fit)
    if size is not None:
        frame.original_hw = (size[1], size[0])


@dataclass
class SourceFrame:
    """One camera frame. index: position of the frame in its topic (before --every);
    image None means it could not be decoded and `error` says why."""

    index: int
    topic: str
    image_id: str
    stamp_ns: int | None
    log_time_ns: int | None
    image: np.ndarray | None
    encoded: bytes | None = None
    media_type: str | None = None
    error: str | None = None
    decode_ms: float = 0.0
    message: ImageMessage | None = None  # the log message it came from, for verbatim copies
    camera: object | None = None  # geometry.CameraView of this frame, set when the log places the camera
    # A JPEG decoded at 1/reduction of its size (only where the network input is that much
    # smaller): image is the reduced one, original_hw the size results are given in.
    reduction: int = 1
    original_hw: tuple[int, int] | None = None
    wall_clock: bool = True  # stamp_ns is a capture time (False: a video's position, from 0)


def decode_message(msg: ImageMessage, index: int, short_side: int | None = None) -> SourceFrame:
    """ImageMessage -> SourceFrame (decoded, or with the reason it could not be); short_side
    as in decode_into."""
    t0 = time.perf_counter()
    frame = SourceFrame(index, msg.topic, f"{msg.topic}#{index}", msg.stamp_ns, msg.log_time_ns, None, message=msg)
    if msg.compressed:
        frame.encoded = msg.data
        frame.media_type = media_type_of(msg.data, msg.format)
        try:
            decode_into(frame, msg.data, short_side)
        except ValueError as e:
            frame.error = str(e)
        if frame.image is None and frame.error is None:
            frame.error = f"corrupt {msg.format or 'compressed'} image"
    else:
        try:
            frame.image = raw_to_bgr(msg.data, msg.width, msg.height, msg.encoding, msg.step)
        except ValueError as e:
            frame.error = str(e)
    frame.decode_ms = (time.perf_counter() - t0) * 1e3
    return frame


def natural_key(name: str) -> tuple[list, str]:
    """A file name -> its sort key in natural order: runs of digits compare as numbers, so
    frames play 1, 2, 10, 10_x, 11 (not 1, 10, 10_x, 11, 2); the name itself breaks ties (01, 1)."""
    # re.split with a group alternates text and digits, text first: the types line up.
    return [int(part) if part.isdigit() else part for part in re.split(r"(\d+)", name)], name


class ImageSource:
    """Iterable of SourceFrame over a log (MCAP, rosbag2 folder, .db3), an image folder or a video file.

    every: keep every Nth frame of each topic; start_s / end_s: a window in seconds from
    the first frame (MCAP log time, video position; folders have no time). Frames that
    cannot be decoded are still yielded (image None, `error` set) so that the consumer
    counts them; after iteration `skipped` counts messages that never became a frame
    (malformed, no decoder) by reason and `notes` holds warnings (e.g. a cut-off
    recording). Frames outside the window or dropped by `every` are not decoded.
    short_side: the network input's short side, when known (it may be set after construction):
    JPEGs from logs and folders are then decoded at reduced size where the network input is
    2x or more smaller (SourceFrame.reduction)."""

    def __init__(
        self, path: str | Path, topics: Sequence[str] | None = None, every: int = 1, start_s: float | None = None, end_s: float | None = None, short_side: int | None = None
    ):
        self.path = Path(path)
        self.short_side = short_side
        if every < 1:
            raise ImageSourceError(f"every must be >= 1, got {every}")
        if start_s is not None and end_s is not None and end_s < start_s:
            raise ImageSourceError(f"end {end_s} s lies before start {start_s} s")
        self.every = every
        # Integer ns, so that a frame exactly on a window edge counts as inside.
        self._start_ns = None if start_s is None else round(start_s * 1e9)
        self._end_ns = None if end_s is None else round(end_s * 1e9)
        self.skipped: Counter[str] = Counter()
        self.notes: list[str] = []
        self.log: LogReader | None = None
        if not self.path.exists():
            raise FileNotFoundError(f"{self.path}: no such file or folder")
        if not_regular(self.path):
            raise ImageSourceError(not_regular(self.path))
        if is_log(self.path):
            self.kind = "log"
            self.log = open_log(self.path, topics)
        elif self.path.is_dir():
            self.kind = "folder"
            self._files = sorted((p for p in self.path.iterdir() if p.suffix.lower() in IMAGE_SUFFIXES and p.is_file()), key=lambda p: natural_key(p.name))
            if not self._files:
                bags = sorted(p.name for p in self.path.iterdir() if p.suffix.lower() in LOG_SUFFIXES)
                hint = f"; it holds {', '.join(bags)} but no metadata.yaml (not a rosbag2 folder): pass the file instead" if bags else ""
                raise ImageSourceError(f"{self.path}: no images ({', '.join(sorted(IMAGE_SUFFIXES))}) in this folder{hint}")
            if start_s is not None or end_s is not None:
                raise ImageSourceError(f"{self.path}: --start/--end need a timed source (a log or a video), not a folder")
        elif self.path.suffix.lower() in VIDEO_SUFFIXES:
            self.kind = "video"
        else:
            raise ImageSourceError(
                f"{self.path}: not an MCAP file, a rosbag2 folder or .db3 bag, an image folder or a video ({', '.join(sorted(VIDEO_SUFFIXES))})"
            )
        if self.kind != "log" and topics and list(topics) != [DEFAULT_TOPIC]:
            raise ImageSourceError(f"{self.path}: --topic only applies to log input (this {self.kind} has the single topic {DEFAULT_TOPIC!r})")

    @property
    def topics(self) -> list[str]:
        """The topics this source yields (for a log: the image topics chosen, as far as known)."""
        if self.log is None:
            return [DEFAULT_TOPIC]
        return self.log.requested or self.log.image_topics()

    def frame_total(self) -> int | None:
        """How many frames iterating will yield, where known without reading them (for a
        progress total): a folder's images, a log's messages on the image topics when the log
        states its counts (as `info` prints them), a video's frame count; None with a
        --start/--end window or where not known."""
        if self._start_ns is not None or self._end_ns is not None:
            return None
        if self.kind == "folder":
            counts = [len(self._files)]
        elif self.kind == "video":
            cap = cv2.VideoCapture(str(self.path))
            frames = int(cap.get(cv2.CAP_PROP_FRAME_COUNT)) if cap.isOpened() else 0
            cap.release()
            counts = [frames] if frames > 0 else None  # some containers do not state it
        else:
            known = self.log.message_counts()
            counts = [known.get(t, 0) for t in self.topics] if known is not None and self.log.complete else None
        if counts is None:
            return None
        return sum(-(-n // self.every) for n in counts)  # every Nth frame of each topic, from its first

    def _in_window(self, offset_ns: int) -> bool:
        return (self._start_ns is None or offset_ns >= self._start_ns) and (self._end_ns is None or offset_ns <= self._end_ns)

    def __iter__(self) -> Iterator[SourceFrame]:
        if self.kind == "folder":
            yield from self._iter_folder()
        elif self.kind == "video":
            yield from self._iter_video()
        else:
            yield from self._iter_log()

    def _iter_log(self) -> Iterator[SourceFrame]:
        counts: Counter[str] = Counter()
        first_log: int | None = None
        try:
            for msg in self.log:
                index = counts[msg.topic]
                counts[msg.topic] += 1
                first_log = msg.log_time_ns if first_log is None else first_log
                if index % self.every or not self._in_window(msg.log_time_ns - first_log):
                    continue
                yield decode_message(msg, index, self.short_side)
        finally:
            self.skipped.update(self.log.skipped)
            if self.log.lost:
                self.notes.append(f"{self.path}: recording cut off: {self.log.lost}")

    def _iter_folder(self) -> Iterator[SourceFrame]:
        for index, file in enumerate(self._files):
            if index % self.every:
                continue
            t0 = time.perf_counter()
            data = file.read_bytes()
            error = None
            media_type = media_type_of(data)
            frame = SourceFrame(index, DEFAULT_TOPIC, file.name, None, None, None, data if media_type else None, media_type)
            try:
                decode_into(frame, data, self.short_side)
            except ValueError as e:
                error = f"{file.name}: {e}"
            if frame.image is None:
                frame.error = error or f"corrupt image file {file.suffix.lower()}"
            frame.decode_ms = (time.perf_counter() - t0) * 1e3
            yield frame

    def _iter_video(self) -> Iterator[SourceFrame]:
        cap = cv2.VideoCapture(str(self.path))
        if not cap.isOpened():
            raise ImageSourceError(f"{self.path}: OpenCV cannot open this video")
        try:
            index = 0
            while True:
                t0 = time.perf_counter()
                if not cap.grab():
                    break
                t_ns = round(cap.get(cv2.CAP_PROP_POS_MSEC) * 1e6)
                if self._end_ns is not None and t_ns > self._end_ns:
                    break
                if index % self.every == 0 and self._in_window(t_ns):
                    ok, image = cap.retrieve()
                    frame = SourceFrame(index, DEFAULT_TOPIC, f"{self.path.name}#{index}", t_ns, None, image if ok else None, wall_clock=False)
                    if not ok:
                        frame.error = "undecodable video frame"
                    frame.decode_ms = (time.perf_counter() - t0) * 1e3
                    yield frame
                index += 1
        finally:
            cap.release()
