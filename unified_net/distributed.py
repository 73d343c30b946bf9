"""torchrun / DistributedDataParallel glue: one process per rank, gloo on CPU, NCCL on CUDA.

Without torchrun's environment (WORLD_SIZE unset or 1) training runs in this process.
"""

from __future__ import annotations

import os

import torch
import torch.distributed as dist


def train_maybe_distributed(cfg, out, resume=None, progress=True, **kwargs):
    from unified_net.train import train

    world = int(os.environ.get("WORLD_SIZE", "1"))
    if world <= 1:
        return train(cfg, out, resume=resume, progress=progress, **kwargs)
    rank = int(os.environ["RANK"])
    local_rank = int(os.environ.get("LOCAL_RANK", "0"))
    cuda = cfg.train.device.startswith("cuda")
    if cuda:
        torch.cuda.set_device(local_rank)
        cfg.train.device = f"cuda:{local_rank}"
    dist.init_process_group("nccl" if cuda else "gloo")
    try:
        log = print if rank == 0 else (lambda *a, **k: None)
        summary = train(cfg, out, resume=resume, progress=progress and rank == 0, rank=rank, world_size=world, log=log, **kwargs)
        dist.barrier()
        return summary if rank == 0 else None
    finally:
        dist.destroy_process_group()
