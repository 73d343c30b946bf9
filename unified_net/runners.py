"""Runners execute the network and return numpy maps: (B, 3, H, W) float32 -> dict[str, ndarray].

The torch and ONNX Runtime runners feed the same parser, so the two paths cannot drift.
"""

from __future__ import annotations

import numpy as np
import torch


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
