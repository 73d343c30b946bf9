"""`unified-net eval`: checkpoint + labelled data -> printed metrics (the paper's Table 2 row
for pose) and optionally a JSON file with every metric as a fraction in [0, 1]."""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

from unified_net.cli.arguments import add_tta_arguments, positive_int, side, thread_count
from unified_net.core.config import SourceConfig
from unified_net.core.outputs import atomic_write, check_outputs, guard_outputs
from unified_net.metrics import EvaluationError


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("--checkpoint", default=None, help="training checkpoint (.pt) or .safetensors model; default: the shipped model")
    p.add_argument(
        "--data",
        action="append",
        default=None,
        metavar="KIND:PATH",
        help="dataset to evaluate on, as in a config: coco_keypoints:ANN.json, yolo:LIST.txt, voc:DIR, seg_masks:DIR, "
        "synthetic:DIR (repeatable; default: the checkpoint config's data.val sources)",
    )
    p.add_argument(
        "--source",
        action="append",
        default=None,
        metavar="NAME",
        help="evaluate only the checkpoint config's data.val source(s) of this name, with their options and split (repeatable)",
    )
    p.add_argument("--images", default=None, metavar="DIR", help="image folder for sources that cannot infer it (coco_keypoints default: images/ beside the JSON)")
    p.add_argument("--limit", type=positive_int, default=None, help="evaluate at most this many images")
    p.add_argument("--json", dest="json_out", default=None, metavar="OUT", help="write the metrics as JSON to OUT")
    p.add_argument("--overwrite", action="store_true", help="replace an existing --json file")
    p.add_argument("--threads", type=thread_count, default=None, help="torch CPU threads")
    p.add_argument("--short-side", type=side, default=None, help="test size: short side in pixels (default: the checkpoint's model.input.test_short_side)")
    p.add_argument("--tracks", action="append", default=None, type=Path, metavar="MATCH.mcap",
                   help="score tracking instead: a match recorded by `unified-net synth --match` (repeatable), run through infer's pipeline; "
                   "MOTA, IDF1 and ID switches of the ball and robots against the recording's identities")
    p.add_argument("--plots", type=Path, default=None, metavar="DIR",
                   help="also draw PNGs into DIR: per detection class the precision-recall curve and F1 against the threshold, the segmentation confusion matrix")
    p.add_argument("--people", type=Path, default=None, metavar="FILE",
                   help="hand-labelled people on the field (YAML, e.g. configs/labels/people_val.yaml): also report how many of them are reported as robots")
    add_tta_arguments(p)
    p.add_argument("--no-progress", action="store_true", help="no progress bar")


def run(args: argparse.Namespace) -> int:
    # The checkpoint and evaluation modules load torch: imported when the command runs.
    from unified_net.evaluation.run import evaluate, format_report
    from unified_net.model.checkpoint import default_model_path
    from unified_net.runtime.tta import parse_tta

    tta = parse_tta(args.tta, args.tta_scales)
    args.checkpoint = args.checkpoint or str(default_model_path())
    if args.tracks:
        return run_tracks(args)
    sources = sources_from_args(args)
    outputs = {"--json": args.json_out} if args.json_out else {}
    inputs = [args.checkpoint, args.images, args.people, *data_inputs(args.checkpoint, sources)]
    if args.plots is not None:  # a folder of plots: new, empty, or (with --overwrite) one of plots only
        check_outputs({"--plots": args.plots}, inputs, overwrite=args.overwrite, folders=True, ours=plots_only)
    # Refused before the evaluation, not after it; locked while it runs.
    with guard_outputs(outputs, inputs, overwrite=args.overwrite):
        try:
            result = evaluate(args.checkpoint, sources, images_dir=args.images, limit=args.limit, progress=not args.no_progress, threads=args.threads, short_side=args.short_side, tta=tta,
                              plots=args.plots, people=args.people)
        except EvaluationError as err:
            print(f"error: {err}", file=sys.stderr)
            return 2
        if tta.enabled:
            print(f"test-time augmentation: {tta.describe()} ({tta.passes} network passes per image)")
        print(format_report(result))
        if args.plots is not None:
            print(f"plots written to {args.plots}: {len(result['plots'])} PNG files")
        if args.json_out:
            out = Path(args.json_out)
            atomic_write(out, lambda f: f.write((json.dumps(result, indent=2) + "\n").encode()))
            print(f"metrics written to {out}")
    return 0


def plots_only(folder: Path) -> str | None:
    """None when `folder` holds nothing but PNG files (earlier plots: --overwrite replaces them)."""
    other = [p.name for p in folder.iterdir() if p.suffix.lower() != ".png"]
    return None if not other else f"it holds files other than plots ({', '.join(sorted(other)[:3])})"


def data_inputs(checkpoint: str, sources, default: str = "val") -> list[Path]:
    """The files and folders the data is read from, for the output guard: `sources`, or the
    checkpoint config's data.<default> sources when None (what eval, tune and export read then)."""
    from unified_net.data.sources import source_inputs
    from unified_net.model.checkpoint import config_of, read_checkpoint

    if sources is None:
        try:
            sources = getattr(config_of(read_checkpoint(checkpoint), checkpoint).data, default)
        except (OSError, ValueError):  # the command itself reports an unreadable checkpoint
            sources = []
    return [p for s in sources for p in source_inputs(s)]


def sources_from_args(args: argparse.Namespace):
    """--data specs and --source names -> SourceConfigs, or None (the config's data.val)."""
    sources = [SourceConfig.parse_spec(spec) for spec in args.data] if args.data else None
    if args.source:
        sources = (sources or []) + named_val_sources(args.checkpoint, args.source)
    return sources


def named_val_sources(checkpoint: str, names: list[str]):
    """The data.val entries of a checkpoint's config whose name (or path stem) is in `names`."""
    from unified_net.model.checkpoint import config_of, read_checkpoint

    cfg = config_of(read_checkpoint(checkpoint), checkpoint)
    by_name = {(s.name or Path(s.path).stem): s for s in cfg.data.val}
    unknown = [n for n in names if n not in by_name]
    if unknown:
        raise ValueError(f"{checkpoint}: no validation source named {', '.join(unknown)}; its config has: {', '.join(by_name) or 'none'}")
    return [by_name[n] for n in names]


def run_tracks(args: argparse.Namespace) -> int:
    """eval --tracks: each match through `infer` (tracking on, JSON lines to a scratch file),
    its tracked balls and robots scored against the recording's identities (motmetrics)."""
    import tempfile

    from unified_net.cli import infer as infer_cli
    from unified_net.tracking.metrics import read_truth, summarise, track_report, tracks_of_lines

    results, accumulators = {}, []
    outputs = {"--json": args.json_out} if args.json_out else {}
    with guard_outputs(outputs, [args.checkpoint, *args.tracks], overwrite=args.overwrite), tempfile.TemporaryDirectory(prefix="unified-net-tracks-") as scratch:
        for log in args.tracks:
            truth = read_truth(log)  # first: a recording without identities fails before the network runs
            lines = Path(scratch) / "tracks.jsonl"
            parser = argparse.ArgumentParser()
            infer_cli.add_arguments(parser)
            infer_args = [str(log), "--jsonl", str(lines), "--model", args.checkpoint, "--overwrite"]
            infer_args += (["--threads", str(args.threads)] if args.threads else []) + (["--no-progress"] if args.no_progress else [])
            infer_cli.infer(parser.parse_args(infer_args))
            results[str(log)], accs = tracks_of_lines(lines, truth)
            accumulators.append(accs)
    for log, result in results.items():
        print("\n".join([f"tracking on {log}:", *track_report(result)]))
    if len(accumulators) > 1:  # the matches together: every object counts once
        results["all"] = summarise(accumulators)
        print("\n".join([f"tracking on all {len(accumulators)} matches:", *track_report(results["all"])]))
    if args.json_out:
        atomic_write(Path(args.json_out), lambda f: f.write((json.dumps(results, indent=2) + "\n").encode()))
        print(f"metrics written to {args.json_out}")
    return 0
