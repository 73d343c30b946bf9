"""Live camera frames: a V4L2 camera (`infer --camera N`) or a stream that FFmpeg reads
(rtsp://, udp://, http:// MJPEG, ...), with latest-frame semantics.

In: a camera index or a stream URL (+ every-Nth). Out: `SourceFrame`s (topic "camera", the
decoded BGR image, a wall-clock capture stamp in integer nanoseconds, index = the frame's
position in the stream) of the newest frame whenever the consumer asks for one. OpenCV reads
the stream in its own thread into a one-slot buffer: a frame that a newer one replaces before
the consumer took it is dropped and counted (`dropped`, and in `skipped` under DROPPED), so
nothing queues up without bound when the network is slower than the camera. Iteration ends
when the stream ends or `stop()` is called.
"""

from __future__ import annotations

import argparse
import re
import threading
import time
from collections import Counter
from collections.abc import Iterator
from pathlib import Path

import cv2

from unified_net.io.image_sources import DEFAULT_TOPIC, ImageSourceError, SourceFrame

# Schemes FFmpeg reads as a live stream (a URL given as the input argument).
STREAM_SCHEMES = ("rtsp", "rtsps", "rtmp", "udp", "tcp", "srt", "http", "https")
DROPPED = "dropped: a newer live frame arrived while the network was busy (only the latest frame is kept)"
OPEN_TIMEOUT_MS = 10_000


def is_stream_url(text: str | Path) -> bool:
    """Whether an input argument names a live stream (scheme://...) rather than a file."""
    match = re.match(r"^([a-zA-Z][a-zA-Z0-9+.-]*)://", str(text))
    return bool(match) and match.group(1).lower() in STREAM_SCHEMES


def input_argument(text: str) -> Path | str:
    """argparse type of infer's input: a stream URL stays text (a Path would fold its "//"),
    anything else is a path."""
    return text if is_stream_url(text) else Path(text)


def camera_index(text: str) -> int:
    """argparse type of --camera: a V4L2 device index >= 0 (/dev/videoN)."""
    if not text.isdigit():
        raise argparse.ArgumentTypeError(f"expected a camera index (0 for /dev/video0), got {text!r}")
    return int(text)


def live_target(args: argparse.Namespace) -> int | str | None:
    """infer's arguments -> the camera index or stream URL to read live, or None for a file
    input; ValueError (one line) for --camera beside an input, no input at all, or options
    that only apply to recordings."""
    if args.camera is not None and args.input is not None:
        raise ValueError(f"--camera {args.camera} reads a live camera: give no input as well (got {args.input})")
    if args.camera is None and args.input is None:
        raise ValueError("no input: give a log, an image folder, a video or a stream URL, or --camera N")
    target = args.camera if args.camera is not None else args.input if isinstance(args.input, str) else None
    if target is not None:
        given = [flag for flag, value in (("--topic", args.topic), ("--start", args.start), ("--end", args.end)) if value is not None]
        if given:
            raise ValueError(f"{' and '.join(given)} only apply to recordings, not to the live {'camera' if args.camera is not None else 'stream'} {target}")
    return target


class LiveSource:
    """Iterable of SourceFrame from a camera (int: V4L2 device index) or a stream URL (str).

    Opening fails with ImageSourceError (one line naming the camera or URL) when OpenCV
    cannot open it within `open_timeout_ms`. The reader thread runs from construction until
    the stream ends, stop() or close() (call it when the source is not iterated to its end);
    `captured` counts the frames read from the stream, `dropped` those replaced in the
    one-slot buffer before they were taken, `waited` those replaced before the first frame
    was taken (while the model loaded). The same attributes as ImageSource where the pipeline and the command use them
    (topics, skipped, notes, log = None, short_side, frame_total())."""

    kind = "live"
    log = None

    def __init__(self, target: int | str, every: int = 1, open_timeout_ms: int = OPEN_TIMEOUT_MS):
        if every < 1:
            raise ImageSourceError(f"every must be >= 1, got {every}")
        self.target, self.every = target, every
        self.name = f"camera {target}" if isinstance(target, int) else str(target)
        self.short_side: int | None = None  # ImageSource's; OpenCV decodes live frames itself
        self.skipped: Counter[str] = Counter()
        self.notes: list[str] = []
        self.captured = 0
        self.dropped = 0
        self.waited = 0  # frames replaced before the consumer took its first one (the model loading)
        params = [cv2.CAP_PROP_OPEN_TIMEOUT_MSEC, open_timeout_ms, cv2.CAP_PROP_READ_TIMEOUT_MSEC, open_timeout_ms]
        backend = cv2.CAP_V4L2 if isinstance(target, int) else cv2.CAP_FFMPEG
        self._cap = cv2.VideoCapture(target, backend, params)
        if not self._cap.isOpened():
            self._cap.release()
            what = "this camera (no V4L2 device with that index, or it is busy)" if isinstance(target, int) else "this stream (FFmpeg could not connect or read it)"
            raise ImageSourceError(f"{self.name}: OpenCV cannot open {what}")
        self._lock = threading.Condition()
        self._slot: SourceFrame | None = None
        self._ended = False
        self._stop = threading.Event()
        self._taken = False  # whether the consumer has taken a frame yet
        self._iterated = False
        self.error: str | None = None
        # Reading starts at once: frames that arrive while the network loads replace each
        # other (counted in `waited`, not as drops) instead of piling up in the stream's buffers.
        self._thread = threading.Thread(target=self._read, name="live-capture", daemon=True)
        self._thread.start()

    @property
    def topics(self) -> list[str]:
        return [DEFAULT_TOPIC]

    def frame_total(self) -> None:
        """A live stream has no known length."""
        return None

    def stop(self) -> None:
        """End the iteration (the frame in hand is still yielded) and stop reading."""
        self._stop.set()
        with self._lock:
            self._lock.notify_all()

    def _read(self) -> None:
        """The reader thread: every frame of the stream into the slot, replacing (dropping) the
        one not yet taken; the end of the stream (or a read error) ends the iteration."""
        index = 0
        try:
            while not self._stop.is_set():
                t0 = time.perf_counter()
                ok, image = self._cap.read()
                stamp = time.time_ns()
                if not ok or image is None:
                    break
                self.captured += 1
                if index % self.every == 0:
                    frame = SourceFrame(index, DEFAULT_TOPIC, f"{DEFAULT_TOPIC}#{index}", stamp, None, image)
                    frame.decode_ms = (time.perf_counter() - t0) * 1e3
                    with self._lock:
                        if self._slot is not None:
                            if self._taken:
                                self.dropped += 1
                            else:
                                self.waited += 1
                        self._slot = frame
                        self._lock.notify_all()
                index += 1
        except Exception as err:  # reported in the notes; the frames so far stay written
            self.error = f"{self.name}: reading stopped: {err}"
        finally:
            with self._lock:
                self._ended = True
                self._lock.notify_all()

    def __iter__(self) -> Iterator[SourceFrame]:
        if self._iterated:
            raise ImageSourceError(f"{self.name}: a live source is iterated once")
        self._iterated = True
        try:
            while True:
                with self._lock:
                    while self._slot is None and not self._ended and not self._stop.is_set():
                        self._lock.wait(0.1)
                    frame, self._slot = self._slot, None
                    self._taken = self._taken or frame is not None
                if frame is None:
                    return
                yield frame
                if self._stop.is_set():
                    return
        finally:
            self.close()

    def close(self) -> None:
        """Stop the reader thread and release the camera or stream; the counts into skipped/notes (once)."""
        self.stop()
        self._thread.join(timeout=OPEN_TIMEOUT_MS / 1e3)
        if self._cap is not None and not self._thread.is_alive():  # never released under a read
            self._cap.release()
            self._cap = None
            if self.dropped:
                self.skipped[DROPPED] += self.dropped
            self.notes.append(f"{self.name}: {self.captured} frames captured, {self.dropped} dropped while the network was busy"
                              + (f", {self.waited} passed before the network was ready" if self.waited else ""))
            if self.error:
                self.notes.append(self.error)
