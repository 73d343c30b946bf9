"""`unified-net eval`: checkpoint + labelled data -> printed metrics (the paper's Table 2 row
for pose) and optionally a JSON file with every metric as a fraction in [0, 1]."""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

from unified_net.cli.arguments import positive_int, side, thread_count
from unified_net.core.config import SourceConfig
from unified_net.core.outputs import atomic_write, guard_outputs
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
    p.add_argument("--no-progress", action="store_true", help="no progress bar")


def run(args: argparse.Namespace) -> int:
    # The checkpoint and evaluation modules load torch: imported when the command runs.
    from unified_net.evaluation.run import evaluate, format_report
    from unified_net.model.checkpoint import default_model_path

    args.checkpoint = args.checkpoint or str(default_model_path())
    sources = sources_from_args(args)
    outputs = {"--json": args.json_out} if args.json_out else {}
    # Refused before the evaluation, not after it; locked while it runs.
    with guard_outputs(outputs, [args.checkpoint, args.images, *(p for s in sources or [] for p in s.input_paths())], overwrite=args.overwrite):
        try:
            result = evaluate(args.checkpoint, sources, images_dir=args.images, limit=args.limit, progress=not args.no_progress, threads=args.threads, short_side=args.short_side)
        except EvaluationError as err:
            print(f"error: {err}", file=sys.stderr)
            return 2
        print(format_report(result))
        if args.json_out:
            out = Path(args.json_out)
            atomic_write(out, lambda f: f.write((json.dumps(result, indent=2) + "\n").encode()))
            print(f"metrics written to {out}")
    return 0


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
