"""The log pipeline of `unified-net infer`: decoded frames -> network -> parser -> writers.

In: the frames of a recording (`SourceFrame`s, see image_sources), a runner ((1, 3, H, W)
float32 -> maps), a FrameParser and writers (log(source, frame, timings_ms)). Out: every frame's
results handed to each writer, and a Summary (frames read / decoded / skipped and why, mean
milliseconds per stage). Decoding (producer thread) and parsing + writing (consumer thread) run
beside the network (calling thread): during its calls when there are spare cores, else between
them (see Pipeline). The command's arguments, model loading and outputs: unified_net.cli.infer.
"""

from __future__ import annotations

import gc
import os
import queue
import threading
import time
from collections import Counter, defaultdict
from collections.abc import Callable, Iterable, Sequence
from dataclasses import dataclass, field, replace
from typing import Protocol

import cv2
import numpy as np

from unified_net.core.preprocess import Letterbox, fit_size, prepare
from unified_net.core.progress import progress
from unified_net.core.results import Frame
from unified_net.io.image_sources import SourceFrame

STAGES = ("decode", "preprocess", "network", "parse", "write")


class FrameWriter(Protocol):
    def log(self, source: SourceFrame, frame: Frame, timings_ms: dict[str, float]) -> None: ...

    def close(self) -> None: ...


@dataclass
class Summary:
    """What a run did. Times in milliseconds per frame, wall time in seconds."""

    read: int = 0  # frames the source yielded
    decoded: int = 0
    processed: int = 0  # frames through the network and written
    skipped: Counter = field(default_factory=Counter)  # reason -> frames
    notes: list[str] = field(default_factory=list)
    stage_ms: dict[str, list[float]] = field(default_factory=lambda: defaultdict(list))
    wall_s: float = 0.0
    interrupted: bool = False
    nonfinite: int = 0  # frames whose network outputs held NaN or inf

    def mean_ms(self, stage: str) -> float:
        values = self.stage_ms.get(stage) or [0.0]
        return sum(values) / len(values)

    @property
    def fps(self) -> float:
        return self.processed / self.wall_s if self.wall_s > 0 else 0.0

    def report(self) -> str:
        lines = [
            f"frames read {self.read}, decoded {self.decoded}, processed {self.processed}"
            + (" (interrupted: outputs hold the frames processed so far)" if self.interrupted else ""),
            f"throughput {self.fps:.1f} frames/s over {self.wall_s:.1f} s",
            "mean ms per frame: " + ", ".join(f"{s} {self.mean_ms(s):.1f}" for s in STAGES if s in self.stage_ms),
        ]
        lines += [f"skipped {n}: {reason}" for reason, n in self.skipped.most_common()]
        return "\n".join(lines + self.notes)


_DONE = object()


class _Failed:
    def __init__(self, error: BaseException):
        self.error = error


def _put(q: queue.Queue, item: object, stop: threading.Event) -> bool:
    """Blocking put that gives up once `stop` is set (so no thread hangs on a full queue)."""
    while not stop.is_set():
        try:
            q.put(item, timeout=0.1)
            return True
        except queue.Full:
            continue
    return False


def _acquire(sem: threading.Semaphore, stop: threading.Event) -> bool:
    """Blocking acquire that gives up once `stop` is set."""
    while not stop.is_set():
        if sem.acquire(timeout=0.1):
            return True
    return False


def available_cores() -> int:
    """CPU cores this process may run on."""
    try:
        return len(os.sched_getaffinity(0))
    except AttributeError:  # not Linux
        return os.cpu_count() or 1


def overlaps_network(runner: Callable) -> bool:
    """Whether decoding and parsing should run while the network runs: only with at least two
    cores beyond the network's own threads (a runner without a `threads` count uses them all).
    Otherwise they would take cores from the network's threads, which then wait for each
    other at every operator, and the network slows by more than the side work costs."""
    threads = getattr(runner, "threads", None) or available_cores()
    return available_cores() - threads >= 2


def all_finite(maps: dict) -> bool:
    """Whether every map is free of NaN and inf (min and max show both: two fast passes)."""
    for m in maps.values():
        m = np.asarray(m)
        if m.size and not (np.isfinite(m.min()) and np.isfinite(m.max())):
            return False
    return True


def network_input(sf: SourceFrame, short_side: int) -> tuple[np.ndarray, Letterbox]:
    """A decoded source frame -> ((1, 3, H, W) network input, Letterbox to its original
    pixels); a frame decoded at reduced size gets the input size and mapping of the original."""
    if sf.reduction > 1:
        h, w = sf.original_hw
        x, lb = prepare(sf.image, net_hw=fit_size(h, w, short_side))
        return x, lb.of_original(h, w, sf.reduction)
    return prepare(sf.image, short_side=short_side)


def source_results(parser, sf: SourceFrame, maps: dict, lb: Letterbox, locate: Callable | None = None) -> Frame:
    """A source frame's network maps (batch of one) -> its Frame in original pixels, with the
    frame's topic, index, stamps and (with `locate`, GroundProjector.locate) ground positions."""
    frame = parser.parse(maps, [lb], image_ids=[sf.image_id], topics=[sf.topic], stamps=[sf.stamp_ns])[0]
    frame = replace(frame, index=sf.index, log_time_ns=sf.log_time_ns, wall_clock=sf.wall_clock)
    return frame if locate is None else locate(sf, frame)


class Pipeline:
    """Decode + preprocess (thread "decode") -> runner (this thread) -> parse + write (thread "write").

    runner: (1, 3, H, W) float32 -> dict of maps; parser: FrameParser; writers: objects
    with log(source, frame, timings_ms). on_frame(n) runs after the n-th network call.
    Schedules: with `overlap` the decode and write threads work while the network runs
    (up to queue_size frames ahead); without it they run between network calls, decoding
    the next frame beside parsing the last, so the network has every core to itself while
    it runs. None picks by the spare cores (overlaps_network). locate(source, frame) -> frame
    adds ground positions after parsing (geometry.GroundProjector.locate; counted in "parse").
    Ctrl-C (KeyboardInterrupt) stops reading, lets the frames already through the network
    be written, and `run` returns with `interrupted` set; the caller closes the writers. A
    source with a stop() method (a live stream) is told to stop when the run ends.
    progress / total: a bar (plain lines in a log) over the frames, towards `total` when the
    source knows it (ImageSource.frame_total)."""

    def __init__(
        self,
        source_iter: Iterable[SourceFrame],
        runner: Callable,
        parser,
        writers: Sequence[FrameWriter],
        short_side: int = 384,
        progress: bool = True,
        on_frame: Callable[[int], None] | None = None,
        queue_size: int = 4,
        overlap: bool | None = None,
        locate: Callable | None = None,
        total: int | None = None,
    ):
        self.source_iter, self.runner, self.parser, self.writers = source_iter, runner, parser, writers
        self.short_side, self.progress, self.on_frame, self.locate = short_side, progress, on_frame, locate
        self.total = total
        self.overlap = overlaps_network(runner) if overlap is None else overlap
        self.summary = Summary()
        self.stop = threading.Event()
        self.inputs: queue.Queue = queue.Queue(maxsize=queue_size if self.overlap else 1)
        self.outputs: queue.Queue = queue.Queue(maxsize=queue_size)
        self.failure: list[BaseException] = []
        # Lock-step: the reader may fetch one frame per token (one token per network call), and
        # the network waits until the writer has finished the previous frame.
        self.may_read = threading.Semaphore(0)
        self.written = threading.Semaphore(0)

    # -- reading (thread "decode") -------------------------------------------------------------
    def read(self) -> None:
        """Every source frame, prepared, into `inputs`, then _DONE (or the error as _Failed)."""
        try:
            for sf in self.source_iter:
                item = self.preprocess(sf)
                if item is None:
                    continue
                if not _put(self.inputs, item, self.stop):
                    return
                if not self.overlap and not _acquire(self.may_read, self.stop):
                    return
            _put(self.inputs, _DONE, self.stop)
        except BaseException as e:  # handed to the main thread, which re-raises it
            _put(self.inputs, _Failed(e), self.stop)

    def preprocess(self, sf: SourceFrame):
        """A source frame -> (frame, network input, letterbox, timings), or None when it is
        skipped (counted by reason)."""
        summary = self.summary
        summary.read += 1
        summary.stage_ms["decode"].append(sf.decode_ms)
        if sf.image is None:
            summary.skipped[sf.error or "undecodable image"] += 1
            return None
        summary.decoded += 1
        t0 = time.perf_counter()
        try:
            x, lb = network_input(sf, self.short_side)
        except ValueError as err:  # an image the network cannot take (extreme aspect ratio)
            summary.skipped[str(err)] += 1
            return None
        return sf, x, lb, {"decode": sf.decode_ms, "preprocess": (time.perf_counter() - t0) * 1e3}

    # -- the network (calling thread) ----------------------------------------------------------
    def run_network(self, bar) -> None:
        """Prepared frames from `inputs` through the runner into `outputs`, until the reader
        is done or `stop` is set; the reader's error is raised here."""
        n = 0
        while not self.stop.is_set():
            try:
                item = self.inputs.get(timeout=0.1)
            except queue.Empty:
                continue
            if item is _DONE:
                break
            if isinstance(item, _Failed):
                raise item.error
            sf, x, lb, timings = item
            if not self.overlap and n > 0 and not _acquire(self.written, self.stop):
                break
            t0 = time.perf_counter()
            maps = self.runner(x)
            timings["network"] = (time.perf_counter() - t0) * 1e3
            self.may_read.release()
            if not _put(self.outputs, (sf, maps, lb, timings), self.stop):
                break
            n += 1
            bar.update(1)
            if self.on_frame is not None:
                self.on_frame(n)

    # -- parsing and writing (thread "write") --------------------------------------------------
    def write(self) -> None:
        """Every item of `outputs` parsed and logged by each writer, until _DONE; an error
        sets `stop` and is raised by `run`."""
        try:
            while True:
                item = self.outputs.get()
                if item is _DONE:
                    return
                sf, maps, lb, timings = item
                t0 = time.perf_counter()
                self.summary.nonfinite += not all_finite(maps)
                frame = self.parse(sf, maps, lb)
                timings["parse"] = (time.perf_counter() - t0) * 1e3
                t0 = time.perf_counter()
                for w in self.writers:
                    w.log(sf, frame, timings)
                timings["write"] = (time.perf_counter() - t0) * 1e3
                self.count(timings)
                self.written.release()
        except BaseException as e:
            self.failure.append(e)
            self.stop.set()

    def parse(self, sf: SourceFrame, maps: dict, lb) -> Frame:
        """The network's maps -> the frame's results (with ground positions when `locate`)."""
        return source_results(self.parser, sf, maps, lb, self.locate)

    # -- summary -------------------------------------------------------------------------------
    def count(self, timings: dict[str, float]) -> None:
        """A frame written: its stage times (decode was counted when read) into the summary."""
        for stage, ms in timings.items():
            if stage != "decode":
                self.summary.stage_ms[stage].append(ms)
        self.summary.processed += 1

    def run(self) -> Summary:
        """The three stages to the end of the source (or Ctrl-C) -> the summary; an error of
        any stage is raised once the others have stopped."""
        # OpenCV's own worker pool would compete with the network's threads and with the other
        # side thread for the same cores; one frame at a time gains nothing from it.
        cv2_threads = cv2.getNumThreads()
        cv2.setNumThreads(1)
        # The libraries' own objects (torch, rerun, onnxruntime: about 200 000) never become
        # garbage; frozen, the collector stops rescanning them, which otherwise stalls a frame
        # every few seconds for tens of milliseconds.
        gc.collect()
        gc.freeze()
        producer = threading.Thread(target=self.read, name="decode", daemon=True)
        consumer = threading.Thread(target=self.write, name="write", daemon=True)
        start = time.perf_counter()
        producer.start()
        consumer.start()
        bar = progress("infer", total=self.total, enabled=self.progress, unit="frame")
        try:
            self.run_network(bar)
        except KeyboardInterrupt:
            self.summary.interrupted = True
        finally:
            bar.close()
            # Let the writer finish what already went through the network (unless it failed:
            # _put gives up once the writer sets `stop`), then stop the reader.
            _put(self.outputs, _DONE, self.stop)
            consumer.join()
            self.stop.set()
            if callable(stop_source := getattr(self.source_iter, "stop", None)):
                stop_source()  # a live source waiting for its next frame (io.live_source)
            producer.join(timeout=10)
            cv2.setNumThreads(cv2_threads)
            gc.unfreeze()
            self.summary.wall_s = time.perf_counter() - start
        if self.failure:
            raise self.failure[0]
        return self.summary


def run_pipeline(source_iter: Iterable[SourceFrame], runner: Callable, parser, writers: Sequence[FrameWriter], **options) -> Summary:
    """Pipeline(...).run(): see Pipeline for the stages and `options`."""
    return Pipeline(source_iter, runner, parser, writers, **options).run()
