"""DistributedDataParallel on CPU: 2 gloo processes == 1 process with the same global batch.

Both runs use float64 models: AdamW divides each gradient element by its own magnitude, so in
float32 the rounding difference between one 4-sample mean and two averaged 2-sample means turns
into full +-lr steps wherever a gradient is ~0 (e.g. conv biases that a BatchNorm cancels), and
no run with another reduction order (or thread count) could match to 1e-5. In float64 that
noise is ~1e-16 and any real difference (sharding, averaging, BatchNorm) still shows.

BatchNorm normalises with batch statistics, and half a global batch has other statistics than
the whole one, so the 2-process run uses train.sync_bn (GlobalBatchNorm2d: the global batch's
statistics, gradients through them) while the 1-process run keeps plain BatchNorm; the
comparison then covers sharding, gradient averaging, BatchNorm and running statistics. The toy
scenes are fully labelled and stay whole in the canvas, so every rank's loss weight sums are
equal and DDP's gradient mean equals the single-process normalisation (each task's loss is
normalised by its own weight sum per rank; see README "Training at scale").
"""

from __future__ import annotations

import json
import os
import socket
import time

import pytest
import torch
import torch.multiprocessing as mp
import yaml
from toy_data import make_toy_samples

from unified_net.core.config import validate_tree
from unified_net.model.checkpoint import read_checkpoint
from unified_net.training.trainer import Trainer, TrainingError

STEPS = 3
TREE = {
    "model": {"planes": 16, "input": {"height": 64, "width": 64, "test_short_side": 64}},
    "tasks": {"robot_pose": {"s2_planes": 8}, "ball_goal": {"weight": 10.0}, "field_lines": {}},
    # Flips and photometric jitter (seeded per item, so identical on any rank); no geometric
    # moves that could push a ball out of the canvas and unbalance the per-rank weight sums.
    "data": {"augment": {"enabled": True, "scale": [1.0, 1.0], "rotation": 0.0, "translation": 0.0}},
    "train": {"batch_size": 4, "lr": 1e-3, "epochs": 5, "max_steps": STEPS, "threads": 1, "seed": 7, "deterministic": True, "sync_bn": True, "nan_policy": "skip"},
}


def sources():
    return [make_toy_samples(6, seed=1), make_toy_samples(4, seed=2)]  # two mixed sources


def poison_second_batch() -> None:
    """From now on in this process, the 2nd training batch gets an infinite field_lines loss
    (in the 2-process run only on rank 1: every rank must still skip that global batch)."""
    from tasks.field_lines import FieldLinesTask

    real_loss, calls = FieldLinesTask.loss, []

    def loss(self, outputs, targets):
        calls.append(1)
        terms = real_loss(self, outputs, targets)
        return {k: v * float("inf") for k, v in terms.items()} if len(calls) == 2 else terms

    FieldLinesTask.loss = loss


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def rank_main(rank: int, world: int, port: int, out: str) -> None:
    """What torchrun starts per rank, with torchrun's environment variables."""
    from unified_net.training.trainer import train_maybe_distributed

    os.environ.update(RANK=str(rank), LOCAL_RANK=str(rank), WORLD_SIZE=str(world), MASTER_ADDR="127.0.0.1", MASTER_PORT=str(port))
    lines = []
    torch.set_default_dtype(torch.float64)
    if rank == 1:
        poison_second_batch()
    train_maybe_distributed(validate_tree(TREE), out, train_sources=sources(), progress=False, log=lines.append)
    if rank == 0:
        with open(os.path.join(out, "rank0.log"), "w") as f:
            f.write("\n".join(lines))


def run_ranks(world: int, out, timeout_s: float = 120) -> None:
    """Start `world` rank processes; a hang (ranks disagreeing on a collective) fails the test."""
    ranks = mp.start_processes(rank_main, args=(world, free_port(), str(out)), nprocs=world, join=False, start_method="spawn")
    deadline = time.time() + timeout_s
    while not ranks.join(timeout=1):  # raises when a rank failed
        if time.time() > deadline:
            for p in ranks.processes:
                p.kill()
            pytest.fail(f"the {world} ranks did not finish within {timeout_s} s (a collective that not every rank reached?)")


@pytest.fixture
def float64():
    torch.set_default_dtype(torch.float64)
    yield
    torch.set_default_dtype(torch.float32)


def test_two_gloo_processes_match_one_process_with_the_same_global_batch(tmp_path, float64, monkeypatch):
    from tasks.field_lines import FieldLinesTask

    monkeypatch.setattr(FieldLinesTask, "loss", FieldLinesTask.loss)  # restored after the test
    poison_second_batch()
    single = Trainer(validate_tree(TREE), tmp_path / "one", train_sources=sources(), progress=False, log=lambda *a: None)
    assert single.param_dtype == torch.float64
    initial = {k: v.clone() for k, v in single.model.state_dict().items()}
    single.run()
    expected = single.model.state_dict()

    run_ranks(2, tmp_path / "two")
    got = read_checkpoint(tmp_path / "two" / "last.pt")["model"]
    moved = max((expected[k] - initial[k]).abs().max().item() for k in expected if expected[k].is_floating_point())
    assert moved > 1e-3  # training changed the weights far beyond the tolerance
    worst = max(((got[k] - expected[k]).abs().max().item(), k) for k in expected if expected[k].is_floating_point())
    assert worst[0] < 1e-5, worst
    rows = [json.loads(line) for line in (tmp_path / "two" / "metrics.jsonl").read_text().splitlines()]
    assert [r["step"] for r in rows] == list(range(1, STEPS + 1))  # rank 1 wrote nothing
    log = (tmp_path / "two" / "rank0.log").read_text()
    assert "2 process(es), gloo" in log and "effective batch size 4 (2 per process)" in log
    assert "non-finite loss of task field_lines at step 1" in log  # found on rank 1, reported by rank 0


def test_global_batch_must_split_evenly_over_processes(tmp_path):
    tree = yaml.safe_load(yaml.safe_dump(TREE))
    tree["train"]["batch_size"] = 3
    with pytest.raises(TrainingError, match="batch_size 3 .* divisible by the 2 processes"):
        Trainer(validate_tree(tree), tmp_path, train_sources=sources(), progress=False, log=lambda *a: None, world_size=2)


def test_cuda_device_without_a_gpu_is_a_clear_error(tmp_path):
    if torch.cuda.is_available():
        pytest.skip("a GPU is present")
    tree = yaml.safe_load(yaml.safe_dump(TREE))
    tree["train"]["device"] = "cuda"
    with pytest.raises(TrainingError, match="no CUDA GPU"):
        Trainer(validate_tree(tree), tmp_path, train_sources=sources(), progress=False, log=lambda *a: None)
