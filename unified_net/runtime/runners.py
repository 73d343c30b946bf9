"""Runners execute the network and return numpy maps: (B, 3, H, W) float32 -> dict[str, ndarray].

The torch and ONNX Runtime runners feed the same parser, so the two paths cannot drift.
`load_runner(path)` opens a checkpoint (torch) or an .onnx model (ONNX Runtime, see
onnx_runner) behind that one interface; infer, eval and tune load their models through it.
"""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path

import numpy as np
import torch

from unified_net.core.config import Config
from unified_net.model.checkpoint import CheckpointError, default_model_path, load_model
from unified_net.runtime.onnx_runner import OnnxRunner

CHECKPOINT_SUFFIXES = (".pt", ".pth", ".safetensors")


class TorchRunner:
    def __init__(self, model: torch.nn.Module, threads: int | None = None, channels_last: bool = True, device: torch.device | str = "cpu"):
        if threads:
            torch.set_num_threads(threads)
        self.threads = threads  # None: torch's default (every core)
        self.channels_last = channels_last
        self.device = torch.device(device)
        self.model = model.eval()
        self.dtype = next(model.parameters()).dtype
        if channels_last:
            self.model = self.model.to(memory_format=torch.channels_last)

    @torch.inference_mode()
    def __call__(self, batch: np.ndarray) -> dict[str, np.ndarray]:
        x = torch.from_numpy(np.ascontiguousarray(batch, dtype=np.float32)).to(self.device, self.dtype)
        if self.channels_last:
            x = x.contiguous(memory_format=torch.channels_last)
        return {k: v.float().cpu().contiguous().numpy() for k, v in self.model(x).items()}


def load_runner(
    path: str | Path | None, backend: str | None = None, threads: int | None = None, spinning: str = "always"
) -> tuple[Callable[[np.ndarray], dict[str, np.ndarray]], Config, int]:
    """A model file -> (runner, its Config, its test short side). `path` None: the shipped
    model. `backend` None: by the file type (.onnx: ONNX Runtime, .pt/.pth/.safetensors: torch,
    any other a CheckpointError); "torch" or "onnx" runs the file with that one (a file it cannot
    read is its CheckpointError). `threads`: the network's CPU threads (None: the library's
    default); `spinning`: the ONNX Runtime workers' (see OnnxRunner)."""
    path = Path(path) if path is not None else default_model_path()
    if backend is None:
        suffix = path.suffix.lower()
        if suffix == ".onnx":
            backend = "onnx"
        elif suffix in CHECKPOINT_SUFFIXES:
            backend = "torch"
        else:
            raise CheckpointError(f"{path}: unknown model file type {path.suffix!r} (expected .onnx, .pt or .safetensors)")
    if backend == "onnx":
        runner = OnnxRunner(path, threads=threads, spinning=spinning)
        cfg = runner.config
    else:
        model, cfg = load_model(path)
        runner = TorchRunner(model, threads=threads)
    return runner, cfg, cfg.model.input.test_short_side
