"""torchrun / DistributedDataParallel glue: one process per rank, gloo on CPU, NCCL on CUDA.

`train_maybe_distributed(cfg, out, ...)` reads torchrun's environment (RANK, WORLD_SIZE,
LOCAL_RANK, MASTER_ADDR/PORT); without it (WORLD_SIZE unset or 1) training runs in this process.
Also: collective helpers that are no-ops in a single process, and synchronised BatchNorm
(PyTorch's SyncBatchNorm on CUDA, `GlobalBatchNorm2d` on CPU, where PyTorch has none).
"""

from __future__ import annotations

import os

import torch
import torch.distributed as dist
from torch import nn


def active() -> bool:
    return dist.is_available() and dist.is_initialized() and dist.get_world_size() > 1


def all_reduce_sum(values: torch.Tensor) -> torch.Tensor:
    """Sum of `values` over all ranks (float64 on CPU, so gloo can carry it anywhere)."""
    if not active():
        return values
    total = values.detach().to("cpu", torch.float64).clone()
    if dist.get_backend() == "nccl":
        total = total.cuda()
    dist.all_reduce(total)
    return total.cpu()


class _AllReduceSum(torch.autograd.Function):
    """Sum over ranks; every rank's input gradient is the sum of all ranks' output gradients
    (each rank's loss depends on the sum)."""

    @staticmethod
    def forward(ctx, x: torch.Tensor) -> torch.Tensor:
        x = x.clone()
        dist.all_reduce(x)
        return x

    @staticmethod
    def backward(ctx, grad: torch.Tensor) -> torch.Tensor:
        grad = grad.clone()
        dist.all_reduce(grad)
        return grad


class GlobalBatchNorm2d(nn.BatchNorm2d):
    """BatchNorm2d that, in training under torch.distributed, normalises with the mean and
    variance of the global batch (all ranks) and back-propagates through them, like
    SyncBatchNorm; works with gloo on CPU. Same parameters and buffers as BatchNorm2d, so
    checkpoints load into the plain model. Two passes (mean, then centred squares) rather
    than E[x^2] - E[x]^2, to match single-process BatchNorm to float rounding."""

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        if not (self.training and active()):
            return super().forward(x)
        c = x.shape[1]
        dtype = x.dtype
        x = x.to(torch.promote_types(dtype, torch.float32))  # statistics of bf16 activations in float32
        count = torch.tensor([x.numel() / c], dtype=x.dtype, device=x.device)
        sums = _AllReduceSum.apply(torch.cat([x.sum((0, 2, 3)), count]))
        n = sums[c]
        mean = sums[:c] / n
        centred = x - mean.view(1, c, 1, 1)
        var = _AllReduceSum.apply((centred * centred).sum((0, 2, 3))) / n
        if self.track_running_stats:
            with torch.no_grad():
                self.num_batches_tracked.add_(1)
                m = self.momentum if self.momentum is not None else 1.0 / float(self.num_batches_tracked)
                self.running_mean.mul_(1 - m).add_(m * mean)
                self.running_var.mul_(1 - m).add_(m * var * (n / (n - 1).clamp(min=1)))
        y = centred * torch.rsqrt(var + self.eps).view(1, c, 1, 1)
        if self.affine:
            y = y * self.weight.view(1, c, 1, 1) + self.bias.view(1, c, 1, 1)
        return y.to(dtype)


def sync_batchnorm(model: nn.Module, device: torch.device) -> nn.Module:
    """Every BatchNorm2d of `model` -> a synchronised one (parameters and buffers kept)."""
    if device.type == "cuda":
        return nn.SyncBatchNorm.convert_sync_batchnorm(model)
    for name, child in model.named_children():
        if type(child) is nn.BatchNorm2d:
            bn = GlobalBatchNorm2d(child.num_features, child.eps, child.momentum, child.affine, child.track_running_stats)
            bn.load_state_dict(child.state_dict())
            if child.affine:
                bn.weight, bn.bias = child.weight, child.bias  # the same Parameter objects
            setattr(model, name, bn)
        else:
            sync_batchnorm(child, device)
    return model


def train_maybe_distributed(cfg, out, resume=None, progress=True, **kwargs):
    """Train in this process, or as one rank of a torchrun job. -> the summary on rank 0, None elsewhere."""
    from unified_net.train import TrainingError, train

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
