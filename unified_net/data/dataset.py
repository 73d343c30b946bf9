"""Samples -> network-ready tensors: augmentation, per-task target encoding, collation.

Item (i, d) of an epoch: sample i augmented for draw d, the draw's position in the epoch's
global order -> (image (3, H, W) float32, {task: {target: ndarray}}), where (H, W) is the
training canvas; item i alone means (i, i). The augmentation RNG is seeded by (seed, epoch, d),
so any worker, any rank and a resumed run draw exactly the same augmentation for the same draw,
and a sample drawn several times in one epoch (an oversampled source: HumanoidRobotPose about
10 times per epoch in configs/unified.yaml) gets a fresh augmentation each time. Seeding by i
gave its copies one augmentation per epoch, which the network learnt by heart: the training
loss tripled at each new epoch.
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Sequence

import numpy as np
import torch

from unified_net.core.config import AugmentConfig
from unified_net.core.preprocess import normalize
from unified_net.core.sample import Sample

if TYPE_CHECKING:  # annotations only: TaskDataset gets its tasks from the caller (the trainer)
    from tasks.base import Task


class SourceList(torch.utils.data.Dataset):
    """Several sources (each a sequence of Samples) seen as one indexable dataset."""

    def __init__(self, sources: Sequence[Sequence[Sample]]):
        self.sources = list(sources)
        self.offsets = np.cumsum([0] + [len(s) for s in self.sources])

    def __len__(self) -> int:
        return int(self.offsets[-1])

    @property
    def sizes(self) -> list[int]:
        return [len(s) for s in self.sources]

    def __getitem__(self, i: int) -> Sample:
        src = int(np.searchsorted(self.offsets, i, side="right") - 1)
        return self.sources[src][i - int(self.offsets[src])]


class TaskDataset(torch.utils.data.Dataset):
    def __init__(self, samples: SourceList, tasks: dict[str, Task], hw: tuple[int, int], augment: AugmentConfig | None, seed: int = 0, test_short_side: int | None = None):
        from unified_net.data.augment import Augmenter

        self.samples = samples
        self.tasks = tasks
        self.hw = hw
        self.seed = seed
        self.epoch = 0
        self.augmenter = Augmenter(augment, hw, seed, test_short_side) if augment is not None and augment.enabled else None

    def set_epoch(self, epoch: int) -> None:
        self.epoch = epoch

    def __len__(self) -> int:
        return len(self.samples)

    def prepare(self, sample: Sample, draw: int) -> Sample:
        from unified_net.data.augment import fit_sample

        if self.augmenter is None:
            return fit_sample(sample, self.hw)
        return self.augmenter(sample, self.augmenter.rng(self.epoch, draw))

    def __getitem__(self, key: int | tuple[int, int]):
        index, draw = key if isinstance(key, tuple) else (key, key)
        s = self.prepare(self.samples[index], draw)
        image = normalize(s.image)[0]
        targets = {name: task.encode(s, self.hw) for name, task in self.tasks.items()}
        return image, targets


def collate(items) -> tuple[torch.Tensor, dict[str, dict[str, torch.Tensor]]]:
    images = torch.from_numpy(np.stack([it[0] for it in items]))
    targets: dict[str, dict[str, torch.Tensor]] = {}
    for name in items[0][1]:
        targets[name] = {k: torch.from_numpy(np.stack([np.asarray(it[1][name][k]) for it in items])) for k in items[0][1][name]}
    return images, targets
