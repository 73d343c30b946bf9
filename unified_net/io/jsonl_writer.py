"""Write inference results as JSON lines: one object per frame.

In: per frame a `SourceFrame` and its `Frame`. Out: `Frame.to_dict()` plus the topic,
the frame index in its topic, the capture stamp (integer ns since the epoch and an ISO
8601 UTC string) and the log time; each line is flushed, so an interrupted run leaves
only complete lines.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from unified_net.core.results import Frame
from unified_net.io.image_sources import SourceFrame


def frame_record(source: SourceFrame, frame: Frame) -> dict:
    d = frame.to_dict()
    d["topic"] = frame.topic or source.topic
    d["frame"] = source.index
    if source.stamp_ns is not None:
        d["stamp_ns"] = int(source.stamp_ns)
        d["capture_time"] = str(np.datetime64(int(source.stamp_ns), "ns")) + "Z"
    if source.log_time_ns is not None:
        d["log_time_ns"] = int(source.log_time_ns)
    return d


class JsonlWriter:
    """Context manager: log(source, frame, timings_ms) appends one line."""

    def __init__(self, path: str | Path):
        self.path = Path(path)
        self._file = open(self.path, "w", encoding="utf-8", buffering=1)

    def __enter__(self) -> JsonlWriter:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def close(self) -> None:
        self._file.close()

    def log(self, source: SourceFrame, frame: Frame, timings_ms: dict[str, float]) -> None:
        self._file.write(json.dumps(frame_record(source, frame)) + "\n")
