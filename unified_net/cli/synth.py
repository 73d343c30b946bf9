"""`unified-net synth`: render a labelled synthetic dataset folder or record a synthetic match.

In: command-line arguments. Out: DIR/images/*.jpg, DIR/masks/*.png, DIR/annotations.json, DIR/COMPLETE
(`--out DIR --count N --seed S`), or an MCAP recording (`--match OUT.mcap --seconds S --fps F
--seed S`); exit code 0, or 2 with one clear message on bad arguments.
"""

from __future__ import annotations

import argparse
import math
import sys
from pathlib import Path

from unified_net.cli.arguments import positive_int
from unified_net.core.field import LEAGUES
from unified_net.synth.dataset import write_dataset
from unified_net.synth.field import SynthError


def add_arguments(parser: argparse.ArgumentParser) -> None:
    what = parser.add_mutually_exclusive_group(required=True)
    what.add_argument("--out", metavar="DIR", help="write a dataset folder (images/, masks/, annotations.json)")
    what.add_argument("--match", metavar="OUT.mcap", help="record a temporally coherent match into an MCAP file")
    parser.add_argument("--count", type=positive_int, default=None, help="number of scenes for --out (required there)")
    parser.add_argument("--seconds", type=float, default=None, help="match length for --match (default 10)")
    parser.add_argument("--fps", type=float, default=None, help="match frame rate for --match (default 10)")
    parser.add_argument("--seed", type=int, default=0, help="random seed: the same seed renders the same images (default 0)")
    parser.add_argument("--width", type=int, default=640, help="image width in pixels (default 640)")
    parser.add_argument("--height", type=int, default=480, help="image height in pixels (default 480)")
    parser.add_argument("--league", choices=sorted(LEAGUES), default="kid", help="field size: kid (9 x 6 m) or adult (14 x 9 m)")
    parser.add_argument("--quality", type=int, default=None, help="JPEG quality (default 92 for --out, 80 for --match)")
    parser.add_argument("--no-masks", action="store_true", help="--match: leave the segmentation PNG out of the ground truth messages")
    parser.add_argument("--overwrite", action="store_true", help="replace an existing dataset folder written by synth (--out) or recording (--match)")
    parser.add_argument("--no-progress", action="store_true", help="no progress bar")


def _fail(message: str) -> int:
    print(f"unified-net synth: error: {message}", file=sys.stderr)
    return 2


MAX_SIDE = 8192  # pixels: larger frames exhaust memory long before they are useful


def run(args: argparse.Namespace) -> int:
    progress = not args.no_progress
    for flag, value in (("--width", args.width), ("--height", args.height)):
        if not 16 <= value <= MAX_SIDE:
            return _fail(f"{flag} must lie in 16..{MAX_SIDE} pixels, got {value}")
    for flag, value in (("--seconds", args.seconds), ("--fps", args.fps)):
        if value is not None and not (math.isfinite(value) and value > 0):
            return _fail(f"{flag} must be a positive finite number, got {value}")
    try:
        if args.out is not None:
            if args.count is None:
                return _fail("--out needs --count N (how many scenes to render)")
            other = [flag for flag, given in (("--seconds", args.seconds is not None), ("--fps", args.fps is not None), ("--no-masks", args.no_masks)) if given]
            if other:
                return _fail(f"{', '.join(other)} belong{'s' if len(other) == 1 else ''} to --match; a dataset folder (--out) is sized by --count and always holds masks")
            path = write_dataset(args.out, args.count, args.seed, args.width, args.height, progress=progress, league=args.league,
                                 quality=92 if args.quality is None else args.quality, overwrite=args.overwrite)
            print(f"wrote {args.count} scenes to {Path(args.out)} ({path.name}, images/, masks/)")
            return 0
        from unified_net.synth.match import render_match  # the mcap and protobuf libraries: only for --match

        if args.count is not None:
            return _fail("--count belongs to --out; a match is sized by --seconds and --fps")
        summary = render_match(args.match, 10.0 if args.seconds is None else args.seconds, 10.0 if args.fps is None else args.fps, args.seed, args.width, args.height, league=args.league,
                               quality=80 if args.quality is None else args.quality, include_masks=not args.no_masks, progress=progress,
                               overwrite=args.overwrite)
        print(f"wrote {summary['frames']} frames ({summary['bytes'] / 1e6:.2f} MB) to {summary['path']}")
        return 0
    except SynthError as err:
        return _fail(str(err))
