"""The training schedule of a config on one CUDA GPU, from a packed copy of its data.

    python -m unified_net.training.gpu_recipe pack  --config configs/unified.yaml --out runs/pack.zip
    python -m unified_net.training.gpu_recipe train --config configs/unified.yaml --pack runs/pack.zip --out OUT
    python -m unified_net.training.gpu_recipe join  OUT/weights --out unified.safetensors

`pack`: the real training sources (their train split, as configured) resized to the training
scale and JPEG-encoded into one zip (unified_net.data.pack), small enough to travel with the
repository to a machine without the data (synthetic sources stay `generate`, rendered there).
`train`: the same config with the sources read from the pack, on cuda with bf16 autocast, a
large batch (lr scaled by sqrt(batch ratio)) and the same number of samples as the config's
schedule, data workers on the CPU cores; then the final weights as FP16 safetensors shards of at
most 16 MiB each (OUT/weights/part-NN.safetensors, the transfer limit of a rented machine).
`join`: the shards -> one shipped model file. On a CPU with --device cpu the same code path
runs a tiny schedule (the tests).
"""

from __future__ import annotations

import argparse
import json
import math
import sys
from pathlib import Path

from safetensors import safe_open
from safetensors.torch import save

from unified_net.core.config import load_config, validate_tree
from unified_net.data.pack import write_pack
from unified_net.data.sources import load_source, source_name
from unified_net.model.checkpoint import FORMAT, atomic_write, read_checkpoint
from unified_net.training.trainer import train

SHARD_BYTES = 16 * 2**20


def pack(config: str, out: str, short_side: int | None = None, quality: int = 80, overrides: list[str] | None = None) -> dict:
    """Config's real training sources -> one pack; short side default: scale 1 of the
    augmentation (the inference size, or the canvas), which keeps the pack of the default
    config near 30 MiB (35 MiB at quality 85), so it travels with the repository within a 64 MiB limit."""
    cfg = load_config(config, overrides)
    aug = cfg.data.augment
    if short_side is None:
        reference = cfg.model.input.test_short_side if aug.scale_reference == "inference" else min(cfg.model.input.height, cfg.model.input.width)
        short_side = int(reference)
    real = [s for s in cfg.data.train if s.kind != "synthetic"]
    sources = [(source_name(s), load_source(s, max_bad_fraction=cfg.data.max_bad_fraction)) for s in real]
    stats = write_pack(out, sources, short_side, quality)
    return {**stats, "short_side": short_side}


def gpu_config(config: str, pack_path: str, batch_size: int, device: str, workers: int, samples: int | None, overrides: list[str] | None = None):
    """The config with its real sources read from the pack, a batch of `batch_size` on
    `device` (bf16 on CUDA), lr scaled by sqrt(batch / config batch), as many samples as the
    config's schedule (or `samples`)."""
    cfg = load_config(config, overrides)
    tree = cfg.model_dump(mode="json")
    for entry, spec in zip(tree["data"]["train"], cfg.data.train):
        if spec.kind != "synthetic":
            entry.update(kind="packed", path=str(pack_path), split="all", images=None, limit=None, options={"source": source_name(spec)}, name=source_name(spec))
    t = cfg.train
    # Without max_steps the schedule is in epochs, which a larger batch takes in fewer steps.
    schedule_samples = samples or (t.max_steps * t.batch_size if t.max_steps else None)
    steps = max(1, schedule_samples // batch_size) if schedule_samples else None
    tree["data"]["val"] = []  # validation happens afterwards, with `unified-net eval`, where the data is
    tree["train"].update(
        batch_size=batch_size,
        lr=t.lr * math.sqrt(batch_size / t.batch_size),
        warmup_steps=round(t.warmup_steps * t.batch_size / batch_size),
        max_steps=steps,
        device=device,
        bf16=device.startswith("cuda"),
        num_workers=workers,
        threads=None,
        checkpoint_every_steps=max(1, steps // 10) if steps else 0,
        channels_last=True,
    )
    return validate_tree(tree, f"{config} (GPU recipe)")


def split_weights(checkpoint: str | Path, folder: str | Path, shard_bytes: int = SHARD_BYTES) -> list[Path]:
    """A checkpoint -> FP16 safetensors shards of at most `shard_bytes` each, every shard
    carrying the config, so that `join` (or any one shard) knows the architecture."""
    ckpt = read_checkpoint(checkpoint)
    meta = {"format": FORMAT, "config": json.dumps(ckpt["config"]), "metadata": json.dumps(ckpt["metadata"])}
    tensors = {k: (v.half() if v.is_floating_point() else v).contiguous() for k, v in ckpt["model"].items()}
    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    shards: list[dict] = [{}]
    size = 0
    for name, tensor in tensors.items():
        nbytes = tensor.numel() * tensor.element_size()
        if nbytes > shard_bytes - 2**20:
            raise ValueError(f"tensor {name} ({nbytes} bytes) does not fit in a {shard_bytes}-byte shard")
        if size + nbytes > shard_bytes - 2**20 and shards[-1]:  # 1 MiB left for the header
            shards.append({})
            size = 0
        shards[-1][name] = tensor
        size += nbytes
    paths = []
    for i, part in enumerate(shards):
        path = folder / f"part-{i:02d}.safetensors"
        data = save(part, metadata={**meta, "shard": f"{i}/{len(shards)}"})
        atomic_write(path, lambda f, d=data: f.write(d))
        paths.append(path)
    return paths


def join_weights(folder: str | Path, out: str | Path) -> Path:
    """Shards written by split_weights -> one shipped FP16 model file."""
    parts = sorted(Path(folder).glob("part-*.safetensors"))
    if not parts:
        raise FileNotFoundError(f"{folder}: no part-NN.safetensors shards")
    tensors, meta = {}, None
    for p in parts:
        with safe_open(str(p), "pt") as f:
            m = dict(f.metadata() or {})
            total = int(m.pop("shard", "0/1").split("/")[1])
            meta = meta or m
            tensors.update({k: f.get_tensor(k) for k in f.keys()})
    if total != len(parts):
        raise ValueError(f"{folder}: {len(parts)} shards found, the shards say {total}")
    atomic_write(Path(out), lambda f: f.write(save(tensors, metadata=meta)))
    return Path(out)


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="python -m unified_net.training.gpu_recipe", description=__doc__.split("\n\n")[0])
    sub = p.add_subparsers(dest="command", required=True)
    a = sub.add_parser("pack", help="pack the config's real training sources into one zip")
    a.add_argument("--config", required=True)
    a.add_argument("--out", required=True)
    a.add_argument("--short-side", type=int, default=None)
    a.add_argument("--quality", type=int, default=80, help="JPEG quality")
    a.add_argument("--set", dest="overrides", action="append", default=[], metavar="KEY=VALUE")
    b = sub.add_parser("train", help="train the config's schedule from a pack (CUDA, bf16, large batch)")
    b.add_argument("--config", required=True)
    b.add_argument("--pack", required=True)
    b.add_argument("--out", required=True)
    b.add_argument("--batch-size", type=int, default=128)
    b.add_argument("--device", default="cuda")
    b.add_argument("--workers", type=int, default=12, help="data loader processes")
    b.add_argument("--samples", type=int, default=None, help="samples to train on (default: the config's schedule)")
    b.add_argument("--set", dest="overrides", action="append", default=[], metavar="KEY=VALUE")
    c = sub.add_parser("join", help="join weight shards into one .safetensors")
    c.add_argument("folder")
    c.add_argument("--out", required=True)
    args = p.parse_args(argv)
    if args.command == "pack":
        stats = pack(args.config, args.out, args.short_side, args.quality, args.overrides)
        print(f"packed {stats['samples']} samples ({stats['bytes'] / 2**20:.1f} MiB, short side {stats['short_side']}) into {args.out}: {stats['per_source']}")
    elif args.command == "train":
        cfg = gpu_config(args.config, args.pack, args.batch_size, args.device, args.workers, args.samples, args.overrides)
        print(f"GPU recipe: {cfg.train.max_steps} steps of {cfg.train.batch_size} on {cfg.train.device} (bf16 {cfg.train.bf16}), lr {cfg.train.lr:.2e}")
        summary = train(cfg, args.out, progress=sys.stderr.isatty())
        parts = split_weights(Path(args.out) / "last.pt", Path(args.out) / "weights")
        print(f"done: {summary['steps']} steps in {summary['seconds']:.0f} s; weights in {len(parts)} shards under {Path(args.out) / 'weights'}")
    else:
        print(f"wrote {join_weights(args.folder, args.out)}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
