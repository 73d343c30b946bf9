"""`unified-net train`: config file + overrides -> a run folder with checkpoints and metrics.

One process by default; under torchrun (`torchrun --nproc_per_node N -m unified_net train ...`)
each process is one DistributedDataParallel rank and train.batch_size stays the global batch.
"""

from __future__ import annotations

import argparse
import os
import time
from pathlib import Path

from unified_net.core.config import load_config
from unified_net.core.outputs import guard_outputs


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("--config", required=True, help="YAML config (see configs/)")
    p.add_argument("--set", dest="overrides", action="append", default=[], metavar="KEY=VALUE", help="override a config key, e.g. --set train.lr=3e-4 (repeatable)")
    p.add_argument("--out", default=None, help="run folder (default: the folder of --resume PATH, else runs/<config stem>-<time>)")
    p.add_argument("--resume", nargs="?", const="auto", default=None, metavar="PATH", help="resume from PATH, or from <out>/last.pt when no path is given")
    p.add_argument("--overwrite", action="store_true", help="start from scratch in a run folder that holds an earlier run (its checkpoints and metrics are removed)")
    p.add_argument("--device", default=None, help="cpu (default) or cuda[:N]; overrides train.device (under torchrun each rank takes cuda:LOCAL_RANK)")
    p.add_argument("--no-progress", action="store_true", help="no progress bar")


def run(args: argparse.Namespace) -> int:
    overrides = list(args.overrides)
    if args.device:
        overrides.append(f"train.device={args.device}")
    cfg = load_config(args.config, overrides)
    resume = None
    if args.resume == "auto":
        if not args.out:
            raise FileNotFoundError("--resume without a path needs --out: the run folder whose last.pt to resume")
        out = Path(args.out)
        resume = out / "last.pt"
        if not resume.is_file():
            raise FileNotFoundError(f"--resume: no {resume} to resume from")
    else:
        resume = Path(args.resume) if args.resume else None
        out = Path(args.out) if args.out else resume.parent if resume else Path("runs") / f"{Path(args.config).stem}-{time.strftime('%Y%m%d-%H%M%S')}"
    from unified_net.training.trainer import check_run_folder, train_maybe_distributed  # torch: only when training

    # Every rank checks here, before any of them can write (rank 0 writes after DDP's start-up).
    check_run_folder(out, resume is not None, args.overwrite)
    # Rank 0 (the one that writes) locks the run folder, so that a second run into it fails at
    # its start. The folder is written into, never replaced: which of its files may be replaced
    # is check_run_folder's rule, hence overwrite here and every folder counted as ours.
    outputs = {"--out": out} if os.environ.get("RANK", "0") == "0" else {}
    with guard_outputs(outputs, overwrite=True, folders=True, ours=lambda _: None):
        summary = train_maybe_distributed(cfg, out, resume=resume, progress=not args.no_progress, overwrite=args.overwrite)
    if summary is not None:
        print(f"done: {summary['steps']} steps, {summary['epochs']} epochs in {summary['seconds']:.0f} s; checkpoints in {out}")
    return 0
