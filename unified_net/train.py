"""Masked joint training from a config: one forward per mixed batch, per-task losses.

Input: a validated Config (+ optional in-memory sources for tests). Output: a run folder with
config.yaml (resolved), metrics.jsonl, last.pt and best.pt (atomic writes, resumable).
"""

from __future__ import annotations

import json
import math
import random
import time
from pathlib import Path
from typing import Sequence

import numpy as np
import torch
from tqdm import tqdm

from unified_net.checkpoint import CheckpointError, atomic_write, read_checkpoint, save_checkpoint
from unified_net.config import Config, dump_config
from unified_net.data.dataset import SourceList, TaskDataset, collate
from unified_net.data.sample import Sample
from unified_net.model import build_model, build_tasks, split_outputs


class TrainingError(RuntimeError):
    """Training cannot go on (non-finite loss, unusable data); the message says where."""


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
    return {"torch": torch.get_rng_state(), "python": list(random.getstate()[1]), "numpy": np.random.get_state()[1].tolist()}


def set_rng_state(state: dict) -> None:
    torch.set_rng_state(state["torch"])
    random.setstate((3, tuple(state["python"]), None))
    np.random.set_state(("MT19937", np.array(state["numpy"], dtype=np.uint32), 624, 0, 0.0))


def load_sources(specs, split_default: str, log) -> list[Sequence[Sample]]:
    from unified_net.data.sources import load_source

    sources = []
    for spec in specs:
        if not Path(spec.path).exists() and spec.kind != "synthetic":
            raise TrainingError(f"data source {spec.kind}:{spec.path}: path not found")
        samples = load_source(spec)
        if len(samples) == 0:
            raise TrainingError(f"data source {spec.kind}:{spec.path} (split {spec.split}) has no usable samples")
        log(f"source {spec.name or Path(spec.path).stem} ({spec.kind}, split {spec.split}): {len(samples)} samples")
        sources.append(samples)
    return sources


def make_sampler(sizes: list[int], weights: list[float], seed: int, rank: int, world: int):
    from unified_net.data.sampling import MixedSampler

    return MixedSampler(sizes, weights, num_samples=None, seed=seed, rank=rank, world_size=world)


class Trainer:
    def __init__(self, cfg: Config, out_dir: str | Path, train_sources=None, val_sources=None, log=print, progress: bool = True, rank: int = 0, world_size: int = 1):
        self.cfg, self.log, self.progress = cfg, log, progress
        self.rank, self.world = rank, world_size
        self.out = Path(out_dir)
        t = cfg.train
        if t.threads:
            torch.set_num_threads(t.threads)
        seed_everything(t.seed, t.deterministic)
        self.device = torch.device(t.device)
        self.tasks = build_tasks(cfg)
        self.model = build_model(cfg, self.tasks, log=log if rank == 0 else (lambda *_: None)).to(self.device)
        if t.channels_last:
            self.model = self.model.to(memory_format=torch.channels_last)
        self.net = self.model
        if world_size > 1:
            if t.sync_bn:
                self.model = torch.nn.SyncBatchNorm.convert_sync_batchnorm(self.model)
            self.net = torch.nn.parallel.DistributedDataParallel(self.model, device_ids=[self.device.index] if self.device.type == "cuda" else None)
        hw = (cfg.model.input.height, cfg.model.input.width)
        train_sources = train_sources if train_sources is not None else load_sources(cfg.data.train, "train", log)
        if not train_sources:
            raise TrainingError("no training data: list sources under data.train in the config")
        self.val_sources = val_sources if val_sources is not None else (load_sources(cfg.data.val, "val", log) if cfg.data.val else [])
        self.train_set = TaskDataset(SourceList(train_sources), self.tasks, hw, cfg.data.augment, t.seed)
        weights = [s.weight for s in cfg.data.train] if len(cfg.data.train) == len(train_sources) else [1.0] * len(train_sources)
        self.sampler = make_sampler(self.train_set.samples.sizes, weights, t.seed, rank, world_size)
        self.val_set = TaskDataset(SourceList(self.val_sources), self.tasks, hw, None, t.seed) if self.val_sources else None
        self.optimizer = torch.optim.AdamW(self.model.parameters(), lr=t.lr, weight_decay=t.weight_decay)
        self.steps_per_epoch = max(1, len(self.sampler) // t.batch_size)
        self.total_steps = t.max_steps or t.epochs * self.steps_per_epoch
        self.scheduler = torch.optim.lr_scheduler.LambdaLR(self.optimizer, lambda s: lr_factor(cfg, s, self.total_steps))
        self.epoch, self.step, self.best = 0, 0, None
        self.history: list[dict] = []

    # -- checkpoints -------------------------------------------------------------------------
    def state(self, position: int) -> dict:
        return {
            "optimizer": self.optimizer.state_dict(),
            "scheduler": self.scheduler.state_dict(),
            "epoch": self.epoch,
            "step": self.step,
            "position": position,  # samples of this epoch already consumed (mid-epoch resume)
            "best": self.best,
            "rng": rng_state(),
        }

    def save(self, name: str, position: int) -> Path:
        path = self.out / f"{name}.pt"
        if self.rank == 0:
            try:
                save_checkpoint(path, self.model, self.cfg, **self.state(position))
            except OSError as err:
                raise TrainingError(f"cannot write checkpoint {path}: {err}; the previous checkpoint is untouched") from None
        return path

    def resume(self, path: str | Path) -> int:
        ckpt = read_checkpoint(path)
        try:
            self.model.load_state_dict(ckpt["model"])
        except RuntimeError as err:
            raise CheckpointError(f"{path}: checkpoint from another architecture: {str(err)[:300]}") from None
        if "optimizer" not in ckpt:
            raise CheckpointError(f"{path}: holds weights only, no training state to resume")
        self.optimizer.load_state_dict(ckpt["optimizer"])
        self.scheduler.load_state_dict(ckpt["scheduler"])
        self.epoch, self.step, self.best = ckpt["epoch"], ckpt["step"], ckpt["best"]
        set_rng_state(ckpt["rng"])
        self.log(f"resumed from {path}: epoch {self.epoch}, step {self.step}, sample {ckpt['position']} of the epoch")
        return int(ckpt["position"])

    # -- loop --------------------------------------------------------------------------------
    def batches(self, start: int):
        """Batches of the current epoch from sample position `start` on."""
        self.sampler.set_epoch(self.epoch)
        self.train_set.set_epoch(self.epoch)
        order = list(iter(self.sampler))[start:]
        bs = self.cfg.train.batch_size
        chunks = [order[i : i + bs] for i in range(0, len(order), bs)]
        chunks = [c for c in chunks if len(c) == bs] or chunks[:1]
        loader = torch.utils.data.DataLoader(
            self.train_set, batch_sampler=chunks, collate_fn=collate, num_workers=self.cfg.train.num_workers, persistent_workers=False
        )
        return loader, len(chunks)

    def to_device(self, images, targets):
        images = images.to(self.device, non_blocking=True)
        if self.cfg.train.channels_last:
            images = images.contiguous(memory_format=torch.channels_last)
        targets = {n: {k: v.to(self.device, non_blocking=True) for k, v in t.items()} for n, t in targets.items()}
        return images, targets

    def train_step(self, images, targets) -> dict[str, float] | None:
        t = self.cfg.train
        with torch.autocast(self.device.type, dtype=torch.bfloat16, enabled=t.bf16):
            outputs = self.net(images)
        outputs = {k: v.float() for k, v in outputs.items()}
        total, logged, per_task = compute_losses(outputs, targets, self.tasks)
        bad = [n for n, v in per_task.items() if not torch.isfinite(v)]
        if bad:
            return self.non_finite(f"loss of task {', '.join(bad)}")
        self.optimizer.zero_grad(set_to_none=True)
        total.backward()
        grads = [p.grad for p in self.model.parameters() if p.grad is not None]
        norm = torch.nn.utils.clip_grad_norm_(self.model.parameters(), t.grad_clip or float("inf"))
        if not torch.isfinite(norm):
            return self.non_finite("gradients (" + ", ".join(sorted(self.tasks)) + ")")
        del grads
        self.optimizer.step()
        self.scheduler.step()
        self.step += 1
        logged["lr"] = self.optimizer.param_groups[0]["lr"]
        return logged

    def non_finite(self, what: str) -> None:
        msg = f"non-finite {what} at step {self.step} (epoch {self.epoch})"
        if self.cfg.train.nan_policy == "skip":
            self.log(f"warning: {msg}; batch skipped")
            self.optimizer.zero_grad(set_to_none=True)
            return None
        raise TrainingError(f"{msg}; stopped. The last good checkpoint is {self.out / 'last.pt'}")

    @torch.no_grad()
    def validate(self) -> dict[str, float]:
        if self.val_set is None:
            return {}
        self.model.eval()
        sums: dict[str, float] = {}
        n = 0
        loader = torch.utils.data.DataLoader(self.val_set, batch_size=self.cfg.train.batch_size, collate_fn=collate, num_workers=self.cfg.train.num_workers)
        for images, targets in loader:
            images, targets = self.to_device(images, targets)
            _, logged, _ = compute_losses(self.model(images), targets, self.tasks)
            for k, v in logged.items():
                sums[k] = sums.get(k, 0.0) + v * len(images)
            n += len(images)
        self.model.train()
        return {f"val.{k}": v / max(1, n) for k, v in sums.items()}

    def is_better(self, metrics: dict[str, float]) -> bool:
        name = self.cfg.train.best_metric
        key = "val.loss" if name == "loss" else (name if name in metrics else f"val.{name}")
        if key not in metrics:
            return self.best is None
        value, lower = metrics[key], name == "loss" or name.endswith("loss")
        if self.best is None or (value < self.best if lower else value > self.best):
            self.best = value
            return True
        return False

    def write_metrics(self, row: dict) -> None:
        self.history.append(row)
        if self.rank == 0:
            with open(self.out / "metrics.jsonl", "a") as f:
                f.write(json.dumps(row) + "\n")

    def run(self, resume: str | Path | None = None) -> dict:
        t = self.cfg.train
        if self.rank == 0:
            self.out.mkdir(parents=True, exist_ok=True)
            atomic_write(self.out / "config.yaml", lambda f: f.write(dump_config(self.cfg).encode()))
        position = self.resume(resume) if resume else 0
        if self.world > 1:
            self.log(f"distributed: {self.world} processes, effective batch size {t.batch_size * self.world}")
        self.model.train()
        started = time.time()
        while self.epoch < t.epochs and self.step < self.total_steps:
            loader, n = self.batches(position)
            bar = tqdm(loader, total=n, desc=f"epoch {self.epoch + 1}/{t.epochs}", disable=not self.progress or self.rank != 0, dynamic_ncols=True)
            for images, targets in bar:
                logged = self.train_step(*self.to_device(images, targets))
                position += len(images) * self.world
                if logged is None:
                    continue
                bar.set_postfix({k: f"{v:.4g}" for k, v in logged.items() if "." not in k and k != "lr"})
                self.write_metrics({"epoch": self.epoch, "step": self.step, **logged})
                if t.checkpoint_every_steps and self.step % t.checkpoint_every_steps == 0:
                    self.save("last", position)
                if self.step >= self.total_steps:
                    break
            epoch_done = position >= len(self.sampler) * self.world or self.step < self.total_steps
            if epoch_done:
                self.epoch += 1
                position = 0
            if self.val_set is not None and (self.epoch % t.val_every == 0 or self.step >= self.total_steps):
                metrics = self.validate()
                self.write_metrics({"epoch": self.epoch, "step": self.step, **metrics})
                self.log("validation: " + ", ".join(f"{k}={v:.4g}" for k, v in metrics.items() if k.count(".") == 1))
                if self.is_better(metrics):
                    self.save("best", position)
            elif self.val_set is None and self.best is None:
                self.best = float("nan")
            self.save("last", position)
            if self.val_set is None:
                self.save("best", position)  # without validation the latest weights are the best we know
        return {"epochs": self.epoch, "steps": self.step, "seconds": time.time() - started, "out": str(self.out), "best": self.best}


def train(cfg: Config, out_dir: str | Path, resume: str | Path | None = None, **kwargs) -> dict:
    return Trainer(cfg, out_dir, **kwargs).run(resume)
