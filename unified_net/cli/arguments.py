"""argparse types shared by the subcommands (their messages name the flag through argparse)."""

from __future__ import annotations

import argparse
import math

MAX_THREADS = 1024  # as train.threads: more threads than this only crash the OpenMP runtime
MAX_SIDE = 4096  # pixels, as model.input.test_short_side: larger inputs exhaust memory before they are useful


def bounded_int(low: int, high: int | None = None, unit: str = ""):
    """-> an argparse type: text -> an integer in low..high (high None: no upper bound)."""

    def parse(text: str) -> int:
        try:
            value = int(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"expected a whole number, got {text!r}") from None
        if value < low or (high is not None and value > high):
            where = f"at least {low}" if high is None else f"in {low}..{high}"
            raise argparse.ArgumentTypeError(f"must be {where}{unit}, got {value}")
        return value

    return parse


positive_int = bounded_int(1)  # text -> an integer >= 1; anything else is argparse's error naming the flag
count = bounded_int(0)  # text -> an integer >= 0
thread_count = bounded_int(1, MAX_THREADS, " threads")
side = bounded_int(1, MAX_SIDE, " pixels")


def positive_float(text: str) -> float:
    """argparse type: text -> a finite number > 0 (not nan, not inf)."""
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a number, got {text!r}") from None
    if not (math.isfinite(value) and value > 0):
        raise argparse.ArgumentTypeError(f"must be a finite number > 0, got {text}")
    return value


def seconds(text: str) -> float:
    """argparse type: text -> a finite number of seconds >= 0."""
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a number of seconds, got {text!r}") from None
    if not (math.isfinite(value) and value >= 0):
        raise argparse.ArgumentTypeError(f"must be a finite number of seconds >= 0, got {text}")
    return value


def positive_seconds(text: str) -> float:
    """argparse type: text -> a finite number of seconds > 0."""
    value = seconds(text)
    if value == 0:
        raise argparse.ArgumentTypeError("must be more than 0 seconds, got 0")
    return value


def add_tta_arguments(p: argparse.ArgumentParser, default: str = "none") -> None:
    """--tta and --tta-scales (infer, eval, bench): checked by runtime.tta.parse_tta when the
    command runs, so that a bad value is the command's one-line error."""
    p.add_argument(
        "--tta", default=default, metavar="MODE", help=f"test-time augmentation for recorded data: none (the real-time setting) or flip (the image and its mirror, averaged); default {default}"
    )
    p.add_argument("--tta-scales", default=None, metavar="S,...", help="also run at these input scales (e.g. 0.8,1.2), each mirrored too with --tta flip; the maps are averaged on the plain grid")
