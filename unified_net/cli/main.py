"""The `unified-net` command: train, eval, export, infer, info, bench, synth.

Each subcommand lives in its own module exposing `add_arguments(parser)` and `run(args) -> int`;
this file only routes: it imports them by name, so none of them imports it (their shared
argparse types are in arguments.py). Expected errors (bad config, data, checkpoint) print one
clear message and exit 2, without a stack trace; SIGINT and SIGTERM stop a command cleanly with
exit code 128 + the signal.
"""

from __future__ import annotations

import argparse
import importlib
import sys

from unified_net.core import signals
from unified_net.core.config import ConfigError

SUBCOMMANDS = {
    "train": ("unified_net.cli.train", "train a network from a YAML config"),
    "eval": ("unified_net.cli.eval", "evaluate a checkpoint (pose AP, detection F1, segmentation IoU)"),
    "tune": ("unified_net.cli.tune", "choose decoding thresholds on validation data and store them in the checkpoint"),
    "export": ("unified_net.cli.export", "export a checkpoint to ONNX (optionally INT8)"),
    "infer": ("unified_net.cli.infer", "run the network on a log (MCAP, rosbag2 folder, .db3 bag), image folder or video, a camera or a stream; write .rrd/.jsonl/.mcap, serve live viewers"),
    "info": ("unified_net.cli.info", "list what a log holds: storage, duration, topics with type, count and rate"),
    "bench": ("unified_net.bench.inference", "measure speed: torch vs ONNX Runtime FP32/INT8 vs the paper's PoseNet"),
    "synth": ("unified_net.cli.synth", "render synthetic RoboCup scenes or a recorded match"),
}


def _load(name: str):
    try:
        return importlib.import_module(SUBCOMMANDS[name][0])
    except ModuleNotFoundError as err:
        if err.name == SUBCOMMANDS[name][0]:
            return None
        raise


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="unified-net", description="One network for RoboCup perception: detection, segmentation, multi-robot pose.")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    for name, (_, help_text) in SUBCOMMANDS.items():
        p = sub.add_parser(name, help=help_text, description=help_text)
        module = _load(name)
        if module is not None:
            module.add_arguments(p)
    return parser


def expected_errors() -> tuple[type[BaseException], ...]:
    # Imported only when an error is to be caught: checkpoint and train load torch, which
    # `unified-net --help` and the commands without a network never need.
    from unified_net.model.checkpoint import CheckpointError
    from unified_net.training.trainer import TrainingError

    errors: list[type[BaseException]] = [ConfigError, CheckpointError, TrainingError, FileNotFoundError, ValueError]
    return tuple(errors)


def main(argv: list[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    if not args.command:
        parser.print_help()
        return 0
    module = _load(args.command)
    if module is None:
        print(f"unified-net {args.command}: not implemented yet", file=sys.stderr)
        return 2
    try:
        with signals.interruptible():
            return int(module.run(args) or 0)
    except KeyboardInterrupt:
        print(f"interrupted ({signals.signal_name()})", file=sys.stderr)
        return signals.exit_code()
    except expected_errors() as err:
        print(f"error: {err}", file=sys.stderr)
        return 2
    except OSError as err:  # the machine's, not the input's: a full disk, a file that cannot be read or written
        print(f"error: {os_error_line(err)}", file=sys.stderr)
        return 2


def os_error_line(err: OSError) -> str:
    """An OSError as one line naming its file (and for a full disk the free space there)."""
    from pathlib import Path

    from unified_net.core.outputs import disk_full, disk_full_error

    if err.filename is None:
        return f"{err.strerror or err}" + (" (a full disk: free some space and run again)" if disk_full(err) else "")
    path = Path(err.filename)
    return str(disk_full_error(path, path.parent)) if disk_full(err) else f"{path}: {err.strerror or err}"


if __name__ == "__main__":
    sys.exit(main())
