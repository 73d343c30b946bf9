"""Masked joint training from a config: one forward per mixed batch, per-task losses.

Input: a validated Config (+ optional in-memory sources for tests), in one process or as one
rank of a torchrun job; train.batch_size is the global batch. Output (rank 0 only): a run
folder with config.yaml (resolved), metrics.jsonl, last.pt and best.pt (atomic writes, exactly
resumable: weights, optimiser, LR schedule, sampler position, epoch/step, RNG states).
"""

from __future__ import annotations

import json
import math
import os
import random
import time
from pathlib import Path
from typing import Sequence

import numpy as np
import torch
import torch.distributed as dist

from tasks.base import describe_unread, unread_labels
from unified_net.core.config import Config, dump_config, require_path
from unified_net.core.outputs import OutputError, disk_full, disk_full_error, stale_temps
from unified_net.core.progress import progress
from unified_net.core.sample import Sample
from unified_net.data.dataset import SourceList, TaskDataset, collate
from unified_net.data.sampling import MixedSampler
from unified_net.data.sources import load_source
from unified_net.evaluation.run import evaluate_samples
from unified_net.model.checkpoint import CheckpointError, atomic_write, load_init_weights, read_checkpoint, save_checkpoint
from unified_net.model.network import build_model, build_tasks, split_outputs
from unified_net.runtime.runners import TorchRunner
from unified_net.training.distributed import all_reduce_sum, sync_batchnorm
from unified_net.training.recording import IMAGES_SHOWN, RECORDING, TrainRecording


class TrainingError(RuntimeError):
    """Training cannot go on (non-finite loss, unusable data); the message says where."""


RUN_FILES = ("config.yaml", "metrics.jsonl", "last.pt", "best.pt", RECORDING)


def check_run_folder(out: Path, resume: bool, overwrite: bool) -> None:
    """Refuse to start a new run over the files of an earlier one in `out` (TrainingError naming
    them) unless it is resumed or `overwrite` is given: a new run would replace its checkpoints
    and append its metrics to the old ones."""
    if resume and overwrite:
        raise TrainingError("--resume continues a run and --overwrite starts one from scratch: pass one of them")
    found = [name for name in RUN_FILES if (Path(out) / name).exists()]
    if found and not resume and not overwrite:
        raise TrainingError(f"{out}: already holds a run ({', '.join(found)}); pass --resume to continue it or --overwrite to start again from scratch")


def bf16_is_fast(device: torch.device) -> bool:
    """Whether bfloat16 autocast speeds up training on `device`: a CUDA GPU with bf16 support, or
    a CPU with AVX-512 BF16 or AMX instructions (2.2x the FP32 step on an AMD EPYC with
    AVX-512 BF16; on a CPU without them it gave no gain)."""
    if device.type == "cuda":
        return torch.cuda.is_available() and torch.cuda.is_bf16_supported()
    cpu = torch.cpu
    return any(getattr(cpu, name, lambda: False)() for name in ("_is_avx512_bf16_supported", "_is_amx_tile_supported"))


def ema_average(decay: float):
    """AveragedModel's avg_fn for an EMA whose decay ramps up as min(decay, (1 + n) / (10 + n))
    over the n updates so far, so that the first steps (far from the final weights) fade fast."""

    def average(averaged: torch.Tensor, current: torch.Tensor, n: torch.Tensor) -> torch.Tensor:
        d = min(decay, (1.0 + float(n)) / (10.0 + float(n)))
        return averaged + (current - averaged) * (1.0 - d) if averaged.is_floating_point() else current

    return average


def compute_losses(outputs: dict[str, torch.Tensor], targets: dict, tasks: dict) -> tuple[torch.Tensor, dict[str, float], dict[str, torch.Tensor]]:
    """-> (weighted total, {"task" / "task.term": value} for logging, {task: task loss tensor})."""
    total = None
    logged: dict[str, float] = {}
    per_task: dict[str, torch.Tensor] = {}
    for name, task in tasks.items():
        terms = task.loss(split_outputs(outputs, name), targets[name])
        task_loss = sum(terms.values())
        per_task[name] = task_loss
        logged[name] = float(task_loss.detach())
        for k, v in terms.items():
            logged[f"{name}.{k}"] = float(v.detach())
        weighted = task.opts.weight * task_loss
        total = weighted if total is None else total + weighted
    logged["loss"] = float(total.detach())
    return total, logged, per_task


def lr_factor(cfg: Config, step: int, total_steps: int) -> float:
    t = cfg.train
    if t.warmup_steps and step < t.warmup_steps:
        return (step + 1) / t.warmup_steps
    if t.schedule == "constant":
        return 1.0
    progress = min(1.0, (step - t.warmup_steps) / max(1, total_steps - t.warmup_steps))
    if t.schedule == "cosine":
        return 0.5 * (1 + math.cos(math.pi * progress))
    return max(0.0, 1.0 - progress) ** 2  # "onecycle": warm-up, then a quadratic decay to 0


def seed_everything(seed: int, deterministic: bool) -> None:
    random.seed(seed)
    np.random.seed(seed % 2**32)
    torch.manual_seed(seed)
    if deterministic:
        torch.use_deterministic_algorithms(True, warn_only=True)


def rng_state() -> dict:
    """Global RNGs (torch, CUDA when present, Python, NumPy) as plain data for a checkpoint."""
    _, keys, pos, has_gauss, cached = np.random.get_state()
    state = {"torch": torch.get_rng_state(), "python": list(random.getstate()[1]), "numpy": {"keys": keys.tolist(), "pos": int(pos), "has_gauss": int(has_gauss), "cached": float(cached)}}
    if torch.cuda.is_available() and torch.cuda.is_initialized():
        state["cuda"] = torch.cuda.get_rng_state()
    return state


def set_rng_state(state: dict) -> None:
    torch.set_rng_state(state["torch"])
    random.setstate((3, tuple(state["python"]), None))
    n = state["numpy"]
    np.random.set_state(("MT19937", np.array(n["keys"], dtype=np.uint32), n["pos"], n["has_gauss"], n["cached"]))
    if "cuda" in state and torch.cuda.is_available():
        torch.cuda.set_rng_state(state["cuda"])


def load_sources(specs, max_bad_fraction: float, log) -> list[Sequence[Sample]]:
    """Config sources -> their samples; reports skipped (unreadable) files per source, and the
    loader stops when more than max_bad_fraction of a source is bad."""
    sources = []
    for spec in specs:
        samples = load_source(spec, max_bad_fraction=max_bad_fraction)
        if len(samples) == 0:
            raise TrainingError(f"data source {spec.kind}:{spec.path} (split {spec.split}) has no usable samples")
        skipped = getattr(samples, "skipped", None) or []
        note = f", {len(skipped)} skipped (first: {skipped[0]})" if skipped else ""
        log(f"source {spec.name or Path(spec.path).stem} ({spec.kind}, split {spec.split}): {len(samples)} samples{note}")
        sources.append(samples)
    return sources


def warn_unread_labels(sources, tasks, log) -> None:
    """One warning line per loaded source with labels or classes no configured task reads
    (rendered-on-demand sources are not walked: their labels are the built-in ones)."""
    for spec, samples in sources:
        if isinstance(samples, list):
            unread = unread_labels(samples, tasks)
            if unread:
                log(f"warning: {describe_unread(spec.name or Path(spec.path).stem, unread)}")


def make_sampler(sizes: list[int], weights: list[float], seed: int, rank: int, world: int):
    return MixedSampler(sizes, weights, num_samples=None, seed=seed, rank=rank, world_size=world)


def parameter_group(name: str) -> str:
    """'heads.ball_goal.x.weight' -> 'head of task ball_goal'; 'backbone.layer1...' -> 'backbone'."""
    parts = name.split(".")
    return f"head of task {parts[1]}" if parts[0] == "heads" else parts[0]


class Trainer:
    """One rank of a (possibly distributed) run; rank 0 alone writes the run folder.

    train.batch_size is the global batch: each of `world_size` processes takes
    batch_size / world_size samples per step from its shard of the epoch's order, so a
    config trains the same on any number of processes (and a run can resume on another).
    """

    def __init__(self, cfg: Config, out_dir: str | Path, train_sources=None, val_sources=None, log=print, progress: bool = True, rank: int = 0, world_size: int = 1,
                 overwrite: bool = False):
        self.cfg, self.log, self.progress, self.overwrite = cfg, log, progress, overwrite
        self.rank, self.world = rank, world_size
        self.out = Path(out_dir)
        t = cfg.train
        if t.batch_size % world_size:
            raise TrainingError(f"train.batch_size {t.batch_size} is the global batch and must be divisible by the {world_size} processes")
        self.local_batch = t.batch_size // world_size
        if t.threads:
            torch.set_num_threads(t.threads)
        seed_everything(t.seed, t.deterministic)
        self.device = torch.device(t.device)
        if self.device.type == "cuda" and not torch.cuda.is_available():
            raise TrainingError(f"train.device {t.device}: no CUDA GPU is visible to torch (use --device cpu)")
        self.bf16 = bf16_is_fast(self.device) if t.bf16 == "auto" else t.bf16
        if t.bf16 == "auto" and rank == 0:
            log(f"train.bf16 auto: bfloat16 autocast {'on' if self.bf16 else 'off'} (this {self.device.type} has {'' if self.bf16 else 'no '}bf16 units)")
        self.tasks = build_tasks(cfg)
        self.model = build_model(cfg, self.tasks, log=log if rank == 0 else (lambda *_: None)).to(self.device)
        if t.init:
            report = load_init_weights(self.model, require_path(t, "init", "weights to start from"), t.init_fresh)
            if rank == 0:
                kept = {k: len(v) for k, v in report.items() if k != "loaded" and v}
                log(f"initialised {len(report['loaded'])} tensors from {t.init}" + (f"; kept fresh: {kept} (e.g. {(report['fresh'] + report['missing'] + report['mismatched'])[:3]})" if kept else ""))
        if t.channels_last:
            self.model = self.model.to(memory_format=torch.channels_last)
        self.param_dtype = next(self.model.parameters()).dtype
        # BatchNorm statistics are averaged with the weights (use_buffers), so the average is a
        # model of its own that validation runs as it is.
        self.ema = torch.optim.swa_utils.AveragedModel(self.model, avg_fn=ema_average(t.ema_decay), use_buffers=True) if t.ema_decay else None
        if self.ema is not None and rank == 0:
            log(f"train.ema_decay {t.ema_decay}: validation and best.pt use the moving average of the weights; last.pt keeps the raw weights beside it")
        self.net = self.model
        if world_size > 1:
            if t.sync_bn:
                self.model = sync_batchnorm(self.model, self.device)
            self.net = torch.nn.parallel.DistributedDataParallel(self.model, device_ids=[self.device.index] if self.device.type == "cuda" else None)
        hw = (cfg.model.input.height, cfg.model.input.width)
        train_sources = train_sources if train_sources is not None else load_sources(cfg.data.train, cfg.data.max_bad_fraction, log)
        if not train_sources:
            raise TrainingError("no training data: list sources under data.train in the config")
        self.val_sources = val_sources if val_sources is not None else (load_sources(cfg.data.val, cfg.data.max_bad_fraction, log) if cfg.data.val else [])
        if rank == 0:
            pairs = [pair for specs, loaded in ((cfg.data.train, train_sources), (cfg.data.val, self.val_sources)) if len(specs) == len(loaded) for pair in zip(specs, loaded)]
            warn_unread_labels(pairs, self.tasks.values(), log)
        self.train_set = TaskDataset(SourceList(train_sources), self.tasks, hw, cfg.data.augment, t.seed, cfg.model.input.test_short_side)
        weights = [s.weight for s in cfg.data.train] if len(cfg.data.train) == len(train_sources) else [1.0] * len(train_sources)
        self.sampler = make_sampler(self.train_set.samples.sizes, weights, t.seed, rank, world_size)
        self.val_set = TaskDataset(SourceList(self.val_sources), self.tasks, hw, None, t.seed) if self.val_sources else None
        if self.val_set is not None and len(self.val_set) < world_size:
            raise TrainingError(f"{len(self.val_set)} validation samples cannot be shared by {world_size} processes")
        self.optimizer = torch.optim.AdamW(self.model.parameters(), lr=t.lr, weight_decay=t.weight_decay)
        self.steps_per_epoch = max(1, len(self.sampler) // self.local_batch)
        self.total_steps = t.max_steps or t.epochs * self.steps_per_epoch
        self.scheduler = torch.optim.lr_scheduler.LambdaLR(self.optimizer, lambda s: lr_factor(cfg, s, self.total_steps))
        self.epoch, self.step, self.best = 0, 0, None
        self.recording: TrainRecording | None = None  # train.rrd, rank 0, while run() runs
        self.consumed = 0  # indices of this rank's shard of the current epoch already trained on
        self.history: list[dict] = []
        self.undefined_metrics: set[str] = set()  # metric names validation left undefined (None)
        self.val_loss_keys: set[str] = set()  # the loss terms among validation's keys

    # -- run folder and checkpoints ----------------------------------------------------------
    def prepare_out(self) -> None:
        """Rank 0: create the run folder, drop temporaries of a write that was killed (and with
        `overwrite` the files of an earlier run), write the resolved config; a folder that cannot
        be written is a TrainingError naming it."""
        try:
            self.out.mkdir(parents=True, exist_ok=True)
            for name in RUN_FILES if self.overwrite else ():
                if (self.out / name).exists():
                    (self.out / name).unlink()
                    self.log(f"removed {self.out / name} of the earlier run (--overwrite)")
            for stale in stale_temps(self.out):  # atomic_write's temporaries: a write that was killed
                stale.unlink()
                self.log(f"removed {stale.name}, left by an interrupted write")
            atomic_write(self.out / "config.yaml", lambda f: f.write(dump_config(self.cfg).encode()))
        except OSError as err:
            raise TrainingError(f"cannot write to the run folder {self.out}: {err.strerror or err}") from None

    def state(self) -> dict:
        return {
            "optimizer": self.optimizer.state_dict(),
            "scheduler": self.scheduler.state_dict(),
            "epoch": self.epoch,
            "step": self.step,
            "position": self.consumed * self.world,  # samples of this epoch's global order consumed
            "sampler": self.sampler.state_dict(consumed=self.consumed),
            "world_size": self.world,
            "best": self.best,
            "rng": rng_state(),
            **({"ema": self.ema.state_dict()} if self.ema is not None else {}),
        }

    @property
    def eval_model(self) -> torch.nn.Module:
        """The weights that validation measures and best.pt keeps: the EMA when train.ema_decay is set."""
        return self.ema.module if self.ema is not None else self.model

    def save(self, name: str) -> Path:
        """last.pt: everything --resume needs; best.pt: the validated weights (the EMA when on)
        with the config and the step, no optimiser state (a third of the size: the file teams copy)."""
        path = self.out / f"{name}.pt"
        if self.rank == 0:
            try:
                if name == "best":
                    save_checkpoint(path, self.eval_model, self.cfg, epoch=self.epoch, step=self.step, best=self.best)
                else:
                    save_checkpoint(path, self.model, self.cfg, **self.state())
            except OutputError as err:  # a full disk: the line names the path and the free space
                raise TrainingError(f"cannot write checkpoint at step {self.step}: {err}") from None
            except OSError as err:
                raise TrainingError(f"cannot write checkpoint {path} at step {self.step}: {err.strerror or err}; the previous {path.name} is untouched") from None
        return path

    def resume(self, path: str | Path) -> None:
        path = Path(path)
        ckpt = read_checkpoint(path)
        missing = [k for k in ("optimizer", "scheduler", "epoch", "step", "position", "sampler", "rng") if k not in ckpt]
        if missing:
            raise CheckpointError(f"{path}: holds no training state to resume (missing {', '.join(missing)})")
        try:
            self.model.load_state_dict(ckpt["model"])
        except RuntimeError as err:
            raise CheckpointError(f"{path}: checkpoint from another architecture: {str(err)[:300]}") from None
        try:
            self.optimizer.load_state_dict(ckpt["optimizer"])
            # Same global order, other shard width when the number of processes changed.
            self.sampler.load_state_dict({**ckpt["sampler"], "world_size": self.world, "position": ckpt["position"] // self.world})
        except ValueError as err:
            raise CheckpointError(f"{path}: does not fit this config: {err}") from None
        self.scheduler.load_state_dict(ckpt["scheduler"])
        if self.ema is not None:
            if "ema" not in ckpt:
                raise CheckpointError(f"{path}: holds no moving average of the weights, but train.ema_decay is {self.cfg.train.ema_decay}; resume with train.ema_decay=0")
            self.ema.load_state_dict(ckpt["ema"])
        self.epoch, self.step, self.best = ckpt["epoch"], ckpt["step"], ckpt["best"]
        set_rng_state(ckpt["rng"])
        if self.rank == 0:
            self.trim_metrics()
        self.log(f"resumed from {path}: epoch {self.epoch}, step {self.step}, sample {ckpt['position']} of the epoch")

    def trim_metrics(self) -> None:
        """Drop metrics rows written after the resumed checkpoint (and a line cut off by a kill),
        so metrics.jsonl reads as one uninterrupted run."""
        path = self.out / "metrics.jsonl"
        if not path.is_file():
            return
        kept = []
        for line in path.read_text().splitlines():
            try:
                row = json.loads(line)
            except json.JSONDecodeError:
                continue
            if row.get("step", 0) <= self.step:
                kept.append(line + "\n")
        atomic_write(path, lambda f: f.write("".join(kept).encode()))

    # -- loop --------------------------------------------------------------------------------
    def batches(self):
        """Loader over the rest of this rank's shard of the current epoch (from self.consumed),
        and the shard position at which the epoch counts as done (the last partial batch is dropped)."""
        self.sampler.set_epoch(self.epoch)
        self.train_set.set_epoch(self.epoch)
        self.consumed = self.sampler.position
        # (sample, draw): the draw's place in the epoch's global order seeds its augmentation,
        # so the repeats of an oversampled sample differ (see data.dataset).
        order = [(int(i), (self.consumed + k) * self.world + self.rank) for k, i in enumerate(self.sampler)]
        bs = self.local_batch
        chunks = [order[i : i + bs] for i in range(0, len(order), bs)]
        if self.consumed == 0:
            chunks = [c for c in chunks if len(c) == bs] or chunks[:1]  # fewer samples than a batch: one short batch
        else:
            chunks = [c for c in chunks if len(c) == bs]
        loader = torch.utils.data.DataLoader(
            self.train_set,
            batch_sampler=chunks,
            collate_fn=collate,
            num_workers=self.cfg.train.num_workers,
            pin_memory=self.device.type == "cuda",
        )
        return loader, len(chunks), self.consumed + sum(len(c) for c in chunks)

    def to_device(self, images, targets):
        # Images follow the model's dtype (float64 models, built under torch.set_default_dtype, check numerics).
        images = images.to(self.device, self.param_dtype, non_blocking=True)
        if self.cfg.train.channels_last:
            images = images.contiguous(memory_format=torch.channels_last)
        targets = {n: {k: v.to(self.device, non_blocking=True) for k, v in t.items()} for n, t in targets.items()}
        return images, targets

    def train_step(self, images, targets) -> dict[str, float] | None:
        """One optimiser step on this rank's part of the global batch -> logged values (averaged
        over ranks), or None when the batch was skipped (non-finite, nan_policy=skip)."""
        t = self.cfg.train
        with torch.autocast(self.device.type, dtype=torch.bfloat16, enabled=self.bf16):
            outputs = self.net(images)
        outputs = {k: v.float() if v.dtype == torch.bfloat16 else v for k, v in outputs.items()}
        total, logged, per_task = compute_losses(outputs, targets, self.tasks)
        # Every rank must take the same decision, or the others would wait in backward's all-reduce.
        finite = all_reduce_sum(torch.tensor([float(torch.isfinite(v)) for v in per_task.values()])) == self.world
        if not finite.all():
            bad = [n for n, ok in zip(per_task, finite) if not ok]
            return self.non_finite(f"loss of task {', '.join(bad)}")
        self.optimizer.zero_grad(set_to_none=True)
        total.backward()  # DDP averages the gradients over ranks here
        grads = {n: p.grad for n, p in self.model.named_parameters() if p.grad is not None}
        norm = torch.nn.utils.get_total_norm(grads.values())  # the same on every rank: DDP averaged them
        if not torch.isfinite(norm):
            groups = sorted({parameter_group(n) for n, g in grads.items() if not torch.isfinite(g).all()})
            return self.non_finite(f"gradients in {', '.join(groups)} (the loss was finite)")
        if t.grad_clip:
            torch.nn.utils.clip_grads_with_norm_(self.model.parameters(), t.grad_clip, norm)
        self.optimizer.step()
        self.scheduler.step()
        if self.ema is not None:
            self.ema.update_parameters(self.model)
        self.step += 1
        keys = sorted(logged)
        averaged = all_reduce_sum(torch.tensor([logged[k] for k in keys], dtype=torch.float64)) / self.world
        logged = {k: float(v) for k, v in zip(keys, averaged)}
        logged["lr"] = self.optimizer.param_groups[0]["lr"]
        return logged

    def non_finite(self, what: str) -> None:
        msg = f"non-finite {what} at step {self.step} (epoch {self.epoch})"
        if self.cfg.train.nan_policy == "skip":
            self.log(f"warning: {msg}; batch skipped (train.nan_policy=skip)")
            self.optimizer.zero_grad(set_to_none=True)
            return None
        raise TrainingError(f"{msg}; stopped (train.nan_policy=stop). {self.last_good()}")

    def last_good(self) -> str:
        """Where a stopped run can be resumed from, as a sentence for its error message."""
        last = self.out / "last.pt"
        return f"The last good checkpoint is {last}" if self.rank != 0 or last.is_file() else f"No checkpoint was written yet (nothing in {self.out} to resume)"

    @torch.no_grad()
    def validate(self) -> dict[str, float]:
        """Validation losses over the whole val set, each rank taking every world-th sample."""
        model = self.eval_model
        model.eval()
        sums: dict[str, float] = {}
        n = 0
        part = torch.utils.data.Subset(self.val_set, range(self.rank, len(self.val_set), self.world))
        loader = torch.utils.data.DataLoader(part, batch_size=self.local_batch, collate_fn=collate, num_workers=self.cfg.train.num_workers)
        with progress("validation losses", total=len(loader), enabled=self.progress and self.rank == 0, unit="batch", leave=False) as bar:
            for images, targets in loader:
                images, targets = self.to_device(images, targets)
                _, logged, _ = compute_losses(model(images), targets, self.tasks)
                for k, v in logged.items():
                    sums[k] = sums.get(k, 0.0) + v * len(images)
                n += len(images)
                bar.update(1)
        keys = sorted(sums)
        totals = all_reduce_sum(torch.tensor([sums[k] for k in keys] + [n], dtype=torch.float64))
        metrics = {f"val.{k}": float(v) / max(1.0, float(totals[-1])) for k, v in zip(keys, totals)}
        self.val_loss_keys = set(metrics)
        if self.rank == 0:
            metrics.update(self.task_metrics())
        self.model.train()
        return metrics

    def task_metrics(self) -> dict[str, float]:
        """The evaluation metrics (pose AP, detection F1, segmentation IoU) on the validation
        samples at the test size, through the same parser as inference: "val.<task>.<metric>"."""
        samples = [s for source in self.val_sources for s in source]
        runner = TorchRunner(self.eval_model, channels_last=self.cfg.train.channels_last, device=self.device)
        result = evaluate_samples(runner, self.cfg.tasks, samples, self.cfg.model.input.test_short_side, where="validation", progress=self.progress, desc="validation metrics")
        flat: dict[str, float] = {}

        def walk(prefix: str, node) -> None:
            if isinstance(node, dict):
                for k, v in node.items():
                    walk(f"{prefix}.{k}", v)
            elif isinstance(node, (int, float)) and not isinstance(node, bool):
                flat[prefix] = float(node)
            elif node is None:  # undefined this time (no ground truth of a class), but a metric
                self.undefined_metrics.add(prefix)

        walk("val", {k: v for k, v in result.items() if k != "num_images"})
        return flat

    def is_better(self, metrics: dict[str, float]) -> bool:
        name = self.cfg.train.best_metric
        key = "val.loss" if name == "loss" else (name if name in metrics else f"val.{name}")
        if key not in metrics:
            if self.rank == 0 and key not in self.undefined_metrics:  # misspelt: best.pt would be just the first epoch
                self.save("last")
                known = ", ".join(sorted(k.removeprefix("val.") for k in metrics)) or "none"
                raise TrainingError(f"train.best_metric {name!r}: validation produces no such metric; it produces: {known}. {self.last_good()}")
            return self.best is None
        value, lower = metrics[key], name == "loss" or name.endswith("loss")
        if self.best is None or (value < self.best if lower else value > self.best):
            self.best = value
            return True
        return False

    def write_metrics(self, row: dict) -> None:
        self.history.append(row)
        if self.recording is not None:
            self.recording.log_row(row)
        if self.rank == 0:
            path = self.out / "metrics.jsonl"
            size = path.stat().st_size if path.exists() else 0
            try:
                with open(path, "a") as f:
                    f.write(json.dumps(row) + "\n")
            except OSError as err:
                os.truncate(path, size)  # no half line: the rows before stay as they were
                if disk_full(err):
                    raise TrainingError(f"step {self.step}: {disk_full_error(path, self.out)}") from None
                raise

    def run(self, resume: str | Path | None = None) -> dict:
        if self.rank == 0:
            self.prepare_out()
        if resume:
            self.resume(resume)
        if self.rank == 0:  # the run as a recording, the earlier rows of a resumed run first
            self.recording = TrainRecording(self.out / RECORDING, self.metrics_rows())
        finished = False
        try:
            result = self._loop()
            finished = True
            return result
        except KeyboardInterrupt:  # Ctrl-C or SIGTERM: the step in flight is discarded
            finished = True  # what was trained is in last.pt: the recording keeps it too
            self.log(f"interrupted at step {self.step} (epoch {self.epoch}). {self.last_good()}")
            raise
        finally:
            if self.recording is not None:
                self.recording.close(keep=finished)  # a failed run leaves the previous train.rrd
                self.recording = None

    def metrics_rows(self) -> list[dict]:
        """metrics.jsonl's rows so far (none in a fresh run folder)."""
        path = self.out / "metrics.jsonl"
        return [json.loads(line) for line in path.read_text().splitlines() if line.strip()] if path.is_file() else []

    def log_validation_images(self) -> None:
        """The first IMAGES_SHOWN validation images with the model's predictions, in train.rrd."""
        from unified_net.core.preprocess import prepare
        from unified_net.decode.parser import FrameParser

        samples = [s for source in self.val_sources for s in source][:IMAGES_SHOWN]
        runner = TorchRunner(self.eval_model, channels_last=self.cfg.train.channels_last, device=self.device)
        parser, frames = FrameParser(self.cfg.tasks), []
        for sample in samples:
            batch, lb = prepare(sample.image, short_side=self.cfg.model.input.test_short_side)
            frames += parser.parse(runner(batch), [lb], image_ids=[sample.image_id])
        self.recording.log_images(self.step, [s.image for s in samples], frames)

    def _loop(self) -> dict:
        t = self.cfg.train
        backend = f", {dist.get_backend()}" if self.world > 1 else ""
        self.log(f"{self.world} process(es){backend} on {t.device}: effective batch size {t.batch_size} ({self.local_batch} per process), {self.steps_per_epoch} steps per epoch")
        self.model.train()
        started = time.time()
        # One bar over the whole schedule (its ETA is the run's), resumed where the run stopped.
        bar = progress("train", total=self.total_steps, enabled=self.progress and self.rank == 0, initial=self.step, unit="step")
        with bar:
            while self.epoch < t.epochs and self.step < self.total_steps:
                self.train_epoch(bar)
        return {"epochs": self.epoch, "steps": self.step, "seconds": time.time() - started, "out": str(self.out), "best": self.best}

    def train_epoch(self, bar) -> None:
        """The rest of the current epoch (or of the schedule), then its checkpoint and, when due,
        validation: last.pt is written before validation, so a long validation loses nothing."""
        t = self.cfg.train
        loader, n, epoch_end = self.batches()
        steps_before = self.step
        for images, targets in loader:
            logged = self.train_step(*self.to_device(images, targets))
            self.consumed += len(images)
            if logged is None:
                continue
            bar.update(1)
            # Tasks the batch does not label have a loss of exactly 0 (masked): left out.
            bar.set_postfix({k: f"{v:.4g}" for k, v in logged.items() if "." not in k and k != "lr" and (k == "loss" or v != 0.0)}, refresh=False)
            self.write_metrics({"epoch": self.epoch, "step": self.step, **logged})
            if t.checkpoint_every_steps and self.step % t.checkpoint_every_steps == 0:
                self.save("last")
            if self.step >= self.total_steps:
                break
        if n and self.step == steps_before:
            raise TrainingError(f"every batch of epoch {self.epoch} was non-finite and skipped; stopped. {self.last_good()}")
        if self.consumed >= epoch_end:
            self.epoch += 1
            self.consumed = 0
            self.sampler.set_epoch(self.epoch)
        self.save("last")
        if self.val_set is not None and (self.epoch % t.val_every == 0 or self.step >= self.total_steps):
            metrics = self.validate()
            self.write_metrics({"epoch": self.epoch, "step": self.step, **metrics})
            if self.recording is not None and self.val_sources:
                self.log_validation_images()
            better = self.is_better(metrics)
            for line in self.validation_report(metrics, better):
                self.log(line)
            if better:
                self.save("best")
                self.save("last")  # with the new best value (otherwise it holds this state already)
        elif self.val_set is None:
            if self.best is None:
                self.best = float("nan")
            self.save("best")  # without validation the latest weights are the best we know

    def validation_report(self, metrics: dict[str, float], better: bool) -> list[str]:
        """Validation as lines for the console: the best_metric first, then per task its
        loss and top-level metrics (per-class values stay in metrics.jsonl)."""
        name = self.cfg.train.best_metric
        key = "val.loss" if name == "loss" else (name if name in metrics else f"val.{name}")
        head = f"validation at step {self.step}: {key.removeprefix('val.')} = {metrics[key]:.4g}" if key in metrics else f"validation at step {self.step}"
        lines = [head + (" (best so far: best.pt)" if better else f" (best: {self.best:.4g})" if self.best is not None else "") + f", loss {metrics.get('val.loss', float('nan')):.4g}"]
        for task in self.tasks:
            values = [f"loss {metrics[f'val.{task}']:.4g}"] if f"val.{task}" in metrics else []
            values += [f"{k.split('.')[2]} {v:.4g}" for k, v in metrics.items() if k.startswith(f"val.{task}.") and k.count(".") == 2 and k not in self.val_loss_keys]
            if values:
                lines.append(f"  {task}: " + ", ".join(values))
        return lines


def train(cfg: Config, out_dir: str | Path, resume: str | Path | None = None, **kwargs) -> dict:
    return Trainer(cfg, out_dir, **kwargs).run(resume)


def train_maybe_distributed(cfg, out, resume=None, progress=True, **kwargs):
    """Train in this process, or as one rank of a torchrun job (one process per rank, gloo on
    CPU, NCCL on CUDA): reads torchrun's environment (RANK, WORLD_SIZE, LOCAL_RANK,
    MASTER_ADDR/PORT); without it (WORLD_SIZE unset or 1) training runs in this process.
    -> the summary on rank 0, None elsewhere."""
    world = int(os.environ.get("WORLD_SIZE", "1"))
    if world <= 1:
        return train(cfg, out, resume=resume, progress=progress, **kwargs)
    rank = int(os.environ["RANK"])
    local_rank = int(os.environ.get("LOCAL_RANK", "0"))
    cuda = cfg.train.device.startswith("cuda")
    if cuda:
        if torch.cuda.device_count() <= local_rank:
            raise TrainingError(f"rank {rank}: local rank {local_rank} needs a GPU, but {torch.cuda.device_count()} are visible")
        torch.cuda.set_device(local_rank)
        cfg.train.device = f"cuda:{local_rank}"
    dist.init_process_group("nccl" if cuda else "gloo")
    try:
        log = kwargs.pop("log", print)
        if rank != 0:
            log = lambda *a, **k: None  # noqa: E731 - only rank 0 reports
        summary = train(cfg, out, resume=resume, progress=progress and rank == 0, rank=rank, world_size=world, log=log, **kwargs)
        dist.barrier()
        return summary if rank == 0 else None
    finally:
        dist.destroy_process_group()
