"""`unified-net infer`: run the network over a recording and write what it saw.

In: a log (.mcap file, rosbag2 folder, .db3 bag), an image folder or a video (see
image_sources), a model (checkpoint or ONNX file). Out: any of a rerun recording (.rrd), JSON
lines and an MCAP with Foxglove image annotations, plus a closing summary (frames read /
decoded / skipped and why, mean milliseconds per stage). The frames go through the pipeline of
unified_net.runtime.infer.
"""

from __future__ import annotations

import argparse
import sys
from collections.abc import Callable
from contextlib import ExitStack
from pathlib import Path

from unified_net.cli.arguments import positive_float, positive_int, seconds, thread_count
from unified_net.cli.info import listing
from unified_net.core import signals
from unified_net.core.memory import reuse_freed_memory
from unified_net.core.outputs import guard_outputs, staged
from unified_net.io.geometry import DEFAULT_GROUND_FRAMES, DEFAULT_MAX_DISTANCE, GroundProjector
from unified_net.io.image_sources import ImageSource
from unified_net.io.jsonl_writer import JsonlWriter
from unified_net.io.log_files import open_log
from unified_net.io.log_reader import NoImageTopicError
from unified_net.runtime.infer import Summary, run_pipeline
from unified_net.synth.field import league_spec


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("input", type=Path, help="a log (.mcap file, rosbag2 folder, .db3 bag), a folder of images or a video file")
    p.add_argument("--model", type=Path, default=None, help="training checkpoint (.pt), shipped model (.safetensors) or ONNX file (.onnx); default: the shipped model")
    p.add_argument("--topic", action="append", default=None, help="image topic to read (repeatable); default: every image topic")
    p.add_argument("--rrd", type=Path, default=None, help="write a rerun recording (open with `rerun FILE`)")
    p.add_argument("--jsonl", type=Path, default=None, help="write one JSON line of results per frame")
    p.add_argument("--mcap-out", type=Path, default=None, help="write an MCAP with the images and foxglove.ImageAnnotations")
    p.add_argument("--every", type=positive_int, default=1, metavar="N", help="process every Nth frame of each topic")
    p.add_argument("--start", type=seconds, default=None, metavar="S", help="skip frames before S seconds from the start")
    p.add_argument("--end", type=seconds, default=None, metavar="S", help="stop after S seconds from the start")
    p.add_argument("--backend", choices=("torch", "onnx"), default=None, help="default: onnx for a .onnx model, else torch")
    p.add_argument("--threads", type=thread_count, default=None, metavar="K", help="CPU threads for the network")
    p.add_argument("--overwrite", action="store_true", help="replace output files that already exist")
    p.add_argument("--league", choices=("kid", "adult"), default="kid", help="field size for the top-down view and the ball radius (kid: 0.075 m, adult: 0.105 m)")
    p.add_argument("--ball-radius", type=positive_float, default=None, metavar="M", help="height of the ball's centre above the ground (default: the league's)")
    p.add_argument("--ground-frame", action="append", default=None, metavar="FRAME",
                   help="TF frame of ground positions, tried in order (repeatable; default: map, then base_footprint)")
    p.add_argument("--max-distance", type=positive_float, default=None, metavar="M", help="drop ground positions farther than this from the camera (default 20 m)")
    p.add_argument("--no-progress", action="store_true", help="no progress bar")


def runner_from_args(args: argparse.Namespace):
    """-> (runner, FrameParser, test short side) for --model (a checkpoint, an ONNX file or,
    None, the shipped default model) run by --backend (None: by the file type), --threads."""
    # torch (and the tasks' heads): imported when the command runs, not by `unified-net --help`.
    from unified_net.decode.parser import FrameParser
    from unified_net.model.checkpoint import CheckpointError, default_model_path
    from unified_net.runtime.runners import load_runner

    path, backend = Path(args.model) if args.model is not None else default_model_path(), args.backend
    if backend is not None and (backend == "onnx") != (path.suffix.lower() == ".onnx"):
        raise CheckpointError(f"{path}: --backend {backend} needs {'an .onnx model' if backend == 'onnx' else 'a checkpoint (.pt/.safetensors)'}")
    # Spinning after a call would take the cores from the decoding and parsing threads.
    runner, cfg, short_side = load_runner(path, backend, args.threads, spinning="in-run")
    return runner, FrameParser(cfg.tasks), short_side


def ground_projector(source: ImageSource, args: argparse.Namespace):
    """The log's CameraInfo and TF -> (a GroundProjector, or None when no topic has both;
    the topics left in pixels only and why, for the summary)."""
    projector = GroundProjector.from_log(
        source.log, source.topics, ground_frames=args.ground_frame or DEFAULT_GROUND_FRAMES,
        ball_radius=league_spec(args.league).ball_diameter / 2 if args.ball_radius is None else args.ball_radius,
        max_distance=DEFAULT_MAX_DISTANCE if args.max_distance is None else args.max_distance,
    )
    missing = [projector.missing(t) for t in source.topics]
    return (None if all(missing) else projector), [m for m in missing if m]


def log_parts(path: Path) -> list[Path]:
    """The files and folders an input consists of: the path, and for a storage file of a
    rosbag2 folder (a metadata.yaml beside it) that folder too, whose metadata names it."""
    return [path, path.parent] if path.is_file() and (path.parent / "metadata.yaml").is_file() else [path]


def infer(args: argparse.Namespace, on_frame: Callable[[int], None] | None = None) -> Summary:
    """Run the whole command; outputs are moved into place when the run completes or is
    interrupted, and removed when it fails."""
    reuse_freed_memory()  # per-frame arrays come back from the heap, not as fresh page-faulted mmaps
    outputs = {k: Path(getattr(args, k)) for k in ("rrd", "jsonl", "mcap_out") if getattr(args, k) is not None}
    # Refused before any work: an output over (a file of) the input or the model, or over another
    # output; locked while the run lasts. Each output is written to a temporary beside it; the
    # writers close first (LIFO), then the temporaries are renamed into place, or removed when
    # the run failed.
    with ExitStack() as stack:
        stack.enter_context(guard_outputs({"--" + k.replace("_", "-"): p for k, p in outputs.items()}, [*log_parts(args.input), args.model], overwrite=args.overwrite))
        source = ImageSource(args.input, topics=args.topic, every=args.every, start_s=args.start, end_s=args.end)
        projector, geometry_notes = ground_projector(source, args) if source.log is not None else (None, [])
        runner, parser, short_side = runner_from_args(args)
        source.short_side = short_side  # large JPEGs are decoded at reduced size from here on
        from unified_net.io.mcap_results import McapResultsWriter  # the mcap and protobuf libraries
        from unified_net.io.rerun_log import RerunLogger  # rerun: about a second to import

        if not outputs:  # said once the input and model are known good, before the work (not after it)
            print("warning: no output requested (--rrd, --jsonl or --mcap-out): the results are only counted", file=sys.stderr)

        partial = {k: stack.enter_context(staged(p)) for k, p in outputs.items()}
        writers: list = []
        if "rrd" in partial:
            writers.append(stack.enter_context(RerunLogger(partial["rrd"], source.topics, field=league_spec(args.league) if projector else None)))
        if "jsonl" in partial:
            writers.append(stack.enter_context(JsonlWriter(partial["jsonl"])))
        if "mcap_out" in partial:
            writers.append(stack.enter_context(McapResultsWriter(partial["mcap_out"])))
        summary = run_pipeline(source, runner, parser, writers, short_side=short_side, progress=not args.no_progress, on_frame=on_frame,
                               locate=projector.locate if projector else None, total=source.frame_total())
    summary.notes += [f"wrote {p}" for p in outputs.values()]
    summary.skipped.update(source.skipped)
    summary.notes[:0] = source.notes
    if projector is not None:
        geometry_notes += [f"{n} frames without ground positions: {reason}" for reason, n in projector.problems.items()]
    summary.notes[:0] = geometry_notes
    return summary


def run(args: argparse.Namespace) -> int:
    try:
        summary = infer(args)
    except NoImageTopicError as err:  # the error line, then what the log does hold
        print(f"error: {err}", file=sys.stderr)
        try:
            print(listing(open_log(args.input, check=False)), file=sys.stderr)
        except (ValueError, OSError):
            pass
        return 2
    print(summary.report(), file=sys.stderr)
    if summary.processed == 0 and not summary.interrupted:
        print("warning: no frame was processed" + (" (every frame was skipped)" if summary.read else " (no frame in the chosen window, topics and --every)"), file=sys.stderr)
    if summary.nonfinite:
        print(f"warning: {summary.nonfinite} of {summary.processed} frames had non-finite network outputs (NaN or inf); their results are empty or partial. "
              f"The model file {args.model or '(shipped)'} may be damaged, or its weights diverged in training", file=sys.stderr)
    if args.rrd is not None:
        print(f"open it with: rerun {args.rrd}", file=sys.stderr)
    return signals.exit_code() if summary.interrupted else 0
