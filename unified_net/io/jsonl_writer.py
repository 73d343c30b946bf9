"""Write inference results as JSON lines: one object per frame.

In: per frame a `SourceFrame` and its `Frame`. Out: the line `json.dumps(frame.to_dict())`,
which holds the results and the frame's place in the recording (topic, frame index in its
topic, capture stamp as integer ns since the epoch and an ISO 8601 UTC string, log time): one
definition of the line, so that the Python API's frames print as the file reads. Each line is
flushed, so an interrupted run leaves only complete lines.
"""

from __future__ import annotations

import json
from pathlib import Path

from unified_net.core.results import Frame
from unified_net.io.image_sources import SourceFrame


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
        self._file.write(json.dumps(frame.to_dict()) + "\n")
