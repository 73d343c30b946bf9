"""torch.distributed helpers for training: collectives that are no-ops in a single process,
and synchronised BatchNorm (PyTorch's SyncBatchNorm on CUDA, `GlobalBatchNorm2d` on CPU, where
PyTorch has none). Starting a run as one rank of a torchrun job (one process per rank, gloo on
CPU, NCCL on CUDA) is train.train_maybe_distributed.
"""

from __future__ import annotations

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
