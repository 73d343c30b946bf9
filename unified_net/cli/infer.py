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

from unified_net.cli.arguments import add_tta_arguments, positive_float, positive_int, positive_seconds, seconds, thread_count
from unified_net.cli.info import listing
from unified_net.core import signals
from unified_net.core.memory import reuse_freed_memory
from unified_net.core.outputs import guard_outputs, staged
from unified_net.io.image_sources import ImageSource
from unified_net.io.jsonl_writer import JsonlWriter
from unified_net.io.live_source import LiveSource, camera_index, input_argument, live_target
from unified_net.io.live_viewers import add_viewer_arguments, viewer_writers
from unified_net.io.log_files import open_log
from unified_net.io.log_reader import NoImageTopicError
from unified_net.runtime.infer import Summary, run_pipeline
from unified_net.synth.field import league_spec
from unified_net.tracking.frames import TopicTrackers


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("input", type=input_argument, nargs="?", default=None,
                   help="a log (.mcap file, rosbag2 folder, .db3 bag), a folder of images, a video file or a live stream URL (rtsp://, udp://, http:// MJPEG, ...)")
    p.add_argument("--camera", type=camera_index, default=None, metavar="N", help="read the live V4L2 camera N (/dev/videoN) instead of an input")
    p.add_argument("--model", type=Path, default=None, help="training checkpoint (.pt), shipped model (.safetensors) or ONNX file (.onnx); default: the shipped model")
    p.add_argument("--topic", action="append", default=None, help="image topic to read (repeatable); default: every image topic")
    p.add_argument("--rrd", type=Path, default=None, help="write a rerun recording (open with `rerun FILE`)")
    p.add_argument("--jsonl", type=Path, default=None, help="write one JSON line of results per frame")
    p.add_argument("--mcap-out", type=Path, default=None, help="write an MCAP with the images, foxglove.ImageAnnotations and the segmentation as a PNG layer")
    p.add_argument("--keep-topics", action="store_true", help="with --mcap-out from an MCAP recording: copy its other topics (CameraInfo, TF, ...) beside the annotations")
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
    p.add_argument("--no-track", action="store_true", help="no tracks: frames stand alone (no track_id or velocity in the results)")
    p.add_argument("--track-max-age", type=positive_seconds, default=None, metavar="S",
                   help="seconds a ball or robot track survives unseen (default: ball 2, robot 4, robot pose 0.5)")
    add_tta_arguments(p)
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    add_viewer_arguments(p)


def mcap_recording(path: Path) -> Path:
    """The MCAP file of an input (the file, or the one .mcap storage file of a rosbag2 folder);
    ValueError naming the input when there is none (--keep-topics copies MCAP records)."""
    from unified_net.io.log_reader import MCAP_MAGIC

    files = sorted(path.glob("*.mcap")) if path.is_dir() else [path]
    if len(files) == 1 and files[0].is_file():
        with open(files[0], "rb") as f:
            if f.read(len(MCAP_MAGIC)) == MCAP_MAGIC:
                return files[0]
    raise ValueError(f"{path}: --keep-topics copies the other topics of an MCAP recording (a .mcap file, or a rosbag2 folder with one .mcap storage file); this input is not one")


def log_parts(path: Path) -> list[Path]:
    """The files and folders an input consists of: the path, and for a storage file of a
    rosbag2 folder (a metadata.yaml beside it) that folder too, whose metadata names it."""
    return [path, path.parent] if path.is_file() and (path.parent / "metadata.yaml").is_file() else [path]


def infer(args: argparse.Namespace, on_frame: Callable[[int], None] | None = None) -> Summary:
    """Run the whole command; outputs are moved into place when the run completes or is
    interrupted, and removed when it fails."""
    from unified_net.runtime.tta import TtaRunner, parse_tta

    tta = parse_tta(args.tta, args.tta_scales)  # a bad value: the one-line error, before any work
    reuse_freed_memory()  # per-frame arrays come back from the heap, not as fresh page-faulted mmaps
    outputs = {k: Path(getattr(args, k)) for k in ("rrd", "jsonl", "mcap_out") if getattr(args, k) is not None}
    # Refused before any work: an output over (a file of) the input or the model, or over another
    # output; locked while the run lasts. Each output is written to a temporary beside it; the
    # writers close first (LIFO), then the temporaries are renamed into place, or removed when
    # the run failed.
    keep_source = mcap_recording(args.input) if args.keep_topics else None
    if args.keep_topics and "mcap_out" not in outputs:
        raise ValueError("--keep-topics copies the input's other topics into --mcap-out: give --mcap-out too")
    with ExitStack() as stack:
        live = live_target(args)  # a camera index or stream URL (flags checked), else None
        inputs = [] if live is not None else log_parts(args.input)
        stack.enter_context(guard_outputs({"--" + k.replace("_", "-"): p for k, p in outputs.items()}, [*inputs, args.model], overwrite=args.overwrite))
        if live is not None:
            source = LiveSource(live, every=args.every)
            stack.callback(source.close)  # closed last: its counts reach the summary below
        else:
            source = ImageSource(args.input, topics=args.topic, every=args.every, start_s=args.start, end_s=args.end)
        # The Python API's pieces; torch (and the tasks' heads) imported once the input is known good.
        from unified_net.api import frame_steps, ground_projector, load

        projector, geometry_notes = ground_projector(source, args.league, args.ball_radius, args.ground_frame, args.max_distance)
        net = load(args.model, args.backend or "auto", args.threads)
        runner, short_side = net.runner, net.short_side
        parser = net.parser if args.no_track else net.parser.for_tracking()  # tracked: weak candidates continue tracks
        if tta.enabled:  # recorded logs only: a multiple of the real-time cost per frame
            runner = TtaRunner.from_tasks(runner, net.config.tasks, tta)
        source.short_side = short_side  # large JPEGs are decoded at reduced size from here on
        from unified_net.io.mcap_results import McapResultsWriter  # the mcap and protobuf libraries
        from unified_net.io.rerun_log import RerunLogger  # rerun: about a second to import

        viewers = viewer_writers(args, stack, source.topics, field=league_spec(args.league) if projector else None)
        if not outputs and not viewers:  # said once the input and model are known good, before the work (not after it)
            print("warning: no output requested (--rrd, --jsonl, --mcap-out or a live viewer): the results are only counted", file=sys.stderr)

        partial = {k: stack.enter_context(staged(p)) for k, p in outputs.items()}
        writers: list = []
        if "rrd" in partial:
            writers.append(stack.enter_context(RerunLogger(partial["rrd"], source.topics, field=league_spec(args.league) if projector else None)))
        if "jsonl" in partial:
            writers.append(stack.enter_context(JsonlWriter(partial["jsonl"])))
        if "mcap_out" in partial:
            writers.append(stack.enter_context(McapResultsWriter(partial["mcap_out"], keep=(keep_source, source.topics) if args.keep_topics else None)))
        writers += viewers
        summary = run_pipeline(source, runner, parser, writers, short_side=short_side, progress=not args.no_progress, on_frame=on_frame,
                               locate=frame_steps(projector, None if args.no_track else TopicTrackers(args.track_max_age, weak=net.parser.weak)),
                               total=source.frame_total(), **({"queue_size": 1} if live is not None else {}))  # live: the newest frames, not a backlog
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
