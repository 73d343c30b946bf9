"""SIGTERM handled as SIGINT: `timeout`, `docker stop` and job schedulers stop a command as
cleanly as Ctrl-C does.

In: the body of a command. Out: inside `interruptible()`, the first SIGINT or SIGTERM raises
KeyboardInterrupt in the main thread (each command then finishes or discards its current item
and closes its outputs validly); `exit_code()` is 128 + the number of that signal.
"""

from __future__ import annotations

import signal
import sys
import threading
from collections.abc import Iterator
from contextlib import contextmanager

_received: list[int] = []  # the signals received inside the current interruptible()


def _interrupt(signum: int, frame) -> None:
    _received.append(signum)
    if len(_received) == 1:
        raise KeyboardInterrupt
    # A second signal while the first one's clean-up runs would leave temporaries behind.
    print(f"{signal.Signals(signum).name} again: still closing the outputs (SIGKILL stops at once)", file=sys.stderr)


@contextmanager
def interruptible() -> Iterator[None]:
    """SIGINT and SIGTERM -> one KeyboardInterrupt while the body runs; handlers restored after.
    Outside the main thread (where Python cannot set handlers) it changes nothing."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    _received.clear()
    previous = {s: signal.signal(s, _interrupt) for s in (signal.SIGINT, signal.SIGTERM)}
    try:
        yield
    finally:
        for s, handler in previous.items():
            signal.signal(s, handler)


def exit_code() -> int:
    """128 + the signal that interrupted the command (SIGINT when none was recorded)."""
    return 128 + (_received[0] if _received else signal.SIGINT)


def signal_name() -> str:
    return signal.Signals(_received[0] if _received else signal.SIGINT).name
