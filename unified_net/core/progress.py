"""One progress convention for every long step: a tqdm bar on a terminal, plain periodic lines
in a log file (where `\\r` bars would pile up), nothing when switched off.

In: the step's name, its total (None: unknown), whether progress is wanted, and the stream
(stderr by default). Out: an object with `update(n)`, `set_postfix(dict)` and `close()` (also a
context manager), as tqdm has; the plain form prints "NAME: done/total (pct), rate, ETA, postfix"
at most every `every_s` seconds and once at the end.
"""

from __future__ import annotations

import sys
import time
from typing import IO

from tqdm import tqdm


def _clock(seconds: float) -> str:
    seconds = int(max(0.0, seconds))
    return f"{seconds // 3600}:{seconds // 60 % 60:02d}:{seconds % 60:02d}"


class PlainProgress:
    """Periodic one-line reports for a stream that is not a terminal."""

    def __init__(self, desc: str, total: int | None, initial: int = 0, unit: str = "it", every_s: float = 30.0, stream: IO | None = None):
        self.desc, self.total, self.n, self.unit, self.every_s = desc, total, initial, unit, every_s
        self.stream = stream or sys.stderr
        self.start_n, self.started = initial, time.monotonic()
        self.last = self.started
        self.postfix = ""

    def set_postfix(self, values: dict, refresh: bool = False) -> None:
        self.postfix = ", ".join(f"{k}={v}" for k, v in values.items())

    def update(self, n: int = 1) -> None:
        self.n += n
        if time.monotonic() - self.last >= self.every_s:
            self.report()

    def report(self) -> None:
        now = time.monotonic()
        self.last = now
        done = self.n - self.start_n
        rate = done / max(now - self.started, 1e-9)
        line = f"{self.desc}: {self.n}" + (f"/{self.total} ({100 * self.n / max(1, self.total):.0f} %)" if self.total else "") + f" {self.unit}"
        if done:
            line += f", {1 / rate:.2f} s/{self.unit}" if rate < 1 else f", {rate:.1f} {self.unit}/s"
            if self.total:
                line += f", ETA {_clock((self.total - self.n) / rate)}"
        if self.postfix:
            line += f", {self.postfix}"
        print(line, file=self.stream, flush=True)

    def close(self) -> None:
        if self.n > self.start_n:
            self.report()

    def __enter__(self):
        return self

    def __exit__(self, *exc) -> None:
        self.close()


def progress(desc: str, total: int | None = None, enabled: bool = True, initial: int = 0, unit: str = "it", stream: IO | None = None, every_s: float = 30.0,
             leave: bool = True):
    """A bar on a terminal, periodic lines elsewhere, nothing when not `enabled`. `leave`:
    False for a step inside another (validation inside training), whose bar is cleared at
    its end on a terminal; the plain lines stay in a log either way."""
    stream = stream or sys.stderr
    if not enabled or getattr(stream, "isatty", lambda: False)():  # tqdm's own disabled bar is the no-op one
        return tqdm(total=total, initial=initial, desc=desc, unit=unit, file=stream, dynamic_ncols=True, disable=not enabled, leave=leave)
    return PlainProgress(desc, total, initial, unit, every_s, stream)
