"""`unified-net tune`: choose the decoding operating points of a checkpoint on labelled data and
write them into a copy of it (its config), so that `infer`, `eval` and `export` use them.

In: --checkpoint (.pt or .safetensors), data as for `eval` (default: the checkpoint config's
data.val sources), --out (.pt: the full checkpoint; .safetensors: a shipped FP16 model).
Out: the chosen per-class blob thresholds and pose grouping thresholds, with the sweep tables.
"""

from __future__ import annotations

import argparse
from pathlib import Path

from unified_net.cli.arguments import thread_count
from unified_net.cli.eval import data_inputs, sources_from_args
from unified_net.core.outputs import guard_outputs


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("--checkpoint", required=True, help="training checkpoint (.pt) or shipped model (.safetensors)")
    p.add_argument("--data", action="append", default=None, metavar="KIND:PATH", help="labelled data, as for eval (repeatable; default: the config's data.val)")
    p.add_argument("--source", action="append", default=None, metavar="NAME", help="only the config's data.val source(s) of this name (repeatable)")
    p.add_argument("--out", required=True, help="where to write the checkpoint with the chosen operating points (.pt or .safetensors)")
    p.add_argument("--overwrite", action="store_true", help="replace an existing --out file")
    p.add_argument("--threads", type=thread_count, default=None, help="torch CPU threads")
    p.add_argument("--no-progress", action="store_true", help="no progress bar")


def run(args: argparse.Namespace) -> int:
    # These load torch: imported when the command runs.
    from unified_net.evaluation.operating_points import choose_operating_points
    from unified_net.evaluation.run import load_samples, validation_sources
    from unified_net.model.checkpoint import save_with_task_options
    from unified_net.runtime.runners import load_runner

    if Path(args.out).suffix not in (".pt", ".safetensors"):
        raise ValueError(f"--out {args.out}: tune writes a checkpoint, so the name must end in .pt or .safetensors (export makes .onnx files)")
    sources = sources_from_args(args)
    # Refused before the sweep, not after it; locked while it runs.
    with guard_outputs({"--out": args.out}, [args.checkpoint, *data_inputs(args.checkpoint, sources)], overwrite=args.overwrite):
        runner, cfg, short_side = load_runner(args.checkpoint, "torch", args.threads)
        sources = sources if sources is not None else validation_sources(cfg, args.checkpoint)
        samples = load_samples(sources, progress=not args.no_progress)
        where = ", ".join(s.path for s in sources)
        chosen, report = choose_operating_points(runner, cfg.tasks, samples, short_side, where, progress=not args.no_progress)
        print("\n".join(report))
        if not chosen:
            raise ValueError(f"{where}: labels neither detections nor poses; no operating point to choose")
        out = save_with_task_options(args.checkpoint, args.out, chosen)
    print(f"operating points {chosen} written to {out}")
    return 0
