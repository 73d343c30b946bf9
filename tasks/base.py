"""What every task provides: options, a head, target encoding, a masked loss, metadata.

A task binds a name, its classes, a head (heads/), the head's codec and a loss weight.
Targets are numpy arrays per sample (collated to tensors); losses are dicts of named
scalars, each normalised by the task's own weight sum so unlabelled samples count zero.
"""

from __future__ import annotations

from typing import Any, ClassVar

import numpy as np
import torch
from pydantic import BaseModel, ConfigDict, Field
from torch import nn

from unified_net.data.sample import Sample


class TaskOptions(BaseModel):
    model_config = ConfigDict(extra="forbid")
    weight: float = Field(1.0, ge=0, allow_inf_nan=False)  # the task's weight in the total loss


class Task:
    Options: ClassVar[type[TaskOptions]] = TaskOptions

    def __init__(self, name: str, options: dict[str, Any] | TaskOptions):
        self.name = name
        self.opts = options if isinstance(options, TaskOptions) else self.Options.model_validate(options)

    def build_head(self, in_channels: int, feature_channels: dict[str, int], planes: int) -> nn.Module:
        raise NotImplementedError

    def encode(self, sample: Sample, hw: tuple[int, int]) -> dict[str, np.ndarray]:
        """One augmented sample on an (H, W) canvas -> this task's targets (numpy)."""
        raise NotImplementedError

    def loss(self, outputs: dict[str, torch.Tensor], targets: dict[str, torch.Tensor]) -> dict[str, torch.Tensor]:
        """Raw maps of this task (keys without the task prefix) + collated targets ->
        named loss terms; their sum is the task loss."""
        raise NotImplementedError

    def metadata(self) -> dict[str, Any]:
        """Names the parser, export metadata and viewers need (classes, keypoints, skeleton)."""
        return {}
