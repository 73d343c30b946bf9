"""`unified-net bench --train`: training throughput, the whole step against the network alone.

In: a config (its data sources, canvas, batch, threads), step counts. Out: two rows measured
side by side in one run, in alternating blocks so that load from other processes hits both
alike: "train-full" (data, augmentation, targets, forward, backward, optimiser, exactly as
`train` runs a step) and "train-network" (the same step on one fixed batch: no data work),
each with samples/s and the arithmetic rate (GFLOP/s, counted as 3x the forward: backward
costs about twice the forward) and its share of the machine's FP32 ceiling. Where the device
has bf16 units, a third row times the fixed-batch step in the other precision
("train-network-fp32" when the config trains in bf16, else "train-network-bf16").
"""

from __future__ import annotations

import tempfile
import time
from dataclasses import dataclass

FULL, NETWORK = "train-full", "train-network"
FP32_CEILING_GFLOPS = 370.0  # practical ONNX Runtime FP32 ceiling on the 2-core dev machine (bench reports shares of it)


@dataclass
class TrainRow:
    backend: str
    config: str
    canvas: str
    batch_size: int
    threads: int
    steps: int
    samples_per_s: float
    gflops_per_s: float
    share_of_ceiling: float


def training_gflop_per_sample(model, hw: tuple[int, int]) -> float:
    """FLOP (in G) of one training sample: forward (2 x MACs) x 3 for forward + backward."""
    from unified_net.model.network import count_gmacs

    was_training = model.training
    model.eval()  # the counter runs a forward without touching BatchNorm statistics
    gmacs = count_gmacs(model, hw)
    model.train(was_training)
    return 3 * 2 * gmacs


def bench_training(cfg, config_name: str, steps: int = 12, block: int = 3, warmup: int = 2, say=print) -> list[TrainRow]:
    """Alternate blocks of `block` full and fixed-batch steps until each has `steps` timed
    steps (after `warmup` untimed steps of each) -> [train-full row, train-network row, and
    where the device has bf16 units the fixed-batch step in the other precision]."""
    import torch

    from unified_net.training.trainer import Trainer, bf16_is_fast

    if steps < 1 or block < 1:
        raise ValueError(f"bench --train needs steps >= 1 and block >= 1, got {steps} and {block}")
    with tempfile.TemporaryDirectory(prefix="unified-net-train-bench-") as tmp:
        trainer = Trainer(cfg, tmp, progress=False, log=say)
        hw = (cfg.model.input.height, cfg.model.input.width)
        per_sample = training_gflop_per_sample(trainer.model, hw)
        trainer.model.train()

        def batches():
            while True:  # epoch after epoch, as `train` goes on (set_epoch starts a new order)
                loader, _, _ = trainer.batches()
                yield from loader
                trainer.epoch += 1

        stream = batches()
        fixed = trainer.to_device(*next(stream))

        def full_step():
            trainer.train_step(*trainer.to_device(*next(stream)))

        def network_step():
            trainer.train_step(*fixed)

        kinds = [(FULL, full_step), (NETWORK, network_step)]
        if bf16_is_fast(trainer.device):
            as_configured = trainer.bf16

            def other_precision_step():
                trainer.bf16 = not as_configured
                try:
                    trainer.train_step(*fixed)
                finally:
                    trainer.bf16 = as_configured

            kinds.append((f"{NETWORK}-{'fp32' if as_configured else 'bf16'}", other_precision_step))
        for _ in range(warmup):
            for _, fn in kinds:
                fn()
        seconds = {name: 0.0 for name, _ in kinds}
        done = {name: 0 for name, _ in kinds}
        while min(done.values()) < steps:
            for name, fn in kinds:
                n = min(block, steps - done[name])
                start = time.perf_counter()
                for _ in range(n):
                    fn()
                seconds[name] += time.perf_counter() - start
                done[name] += n
        rows = []
        for name, _ in kinds:
            rate = done[name] * trainer.local_batch / seconds[name]
            gflops = rate * per_sample
            share = round(gflops / FP32_CEILING_GFLOPS, 4)
            rows.append(TrainRow(name, config_name, f"{hw[1]}x{hw[0]}", trainer.local_batch, torch.get_num_threads(), done[name], round(rate, 3), round(gflops, 1), share))
    return rows


def report(rows: list[TrainRow]) -> list[str]:
    """Rows -> printable lines: a table, the full/network ratio and the targets."""
    lines = ["| backend | config | canvas | batch | threads | steps | samples/s | GFLOP/s | share of 370 GFLOP/s |", "|---|---|---|---|---|---|---|---|---|"]
    lines += [f"| {r.backend} | {r.config} | {r.canvas} | {r.batch_size} | {r.threads} | {r.steps} | {r.samples_per_s:.2f} | {r.gflops_per_s:.0f} | {100 * r.share_of_ceiling:.1f} % |" for r in rows]
    by = {r.backend: r for r in rows}
    ratio = by[FULL].samples_per_s / by[NETWORK].samples_per_s
    lines.append("")
    lines.append(f"whole training step vs network step alone: {ratio:.2f}x (target >= 0.9x) {'PASS' if ratio >= 0.9 else 'MISS'}")
    lines.append(f"network step: {100 * by[NETWORK].share_of_ceiling:.1f} % of 370 GFLOP/s (the issue's start: about 35 %)")
    for other in (r for r in rows if r.backend.startswith(NETWORK + "-")):
        bf16, fp32 = (other, by[NETWORK]) if other.backend.endswith("bf16") else (by[NETWORK], other)
        lines.append(f"network step in bf16 autocast vs FP32: {bf16.samples_per_s / fp32.samples_per_s:.2f}x (the config trains in {'bf16' if other is fp32 else 'FP32'})")
    return lines
