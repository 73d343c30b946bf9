"""Which samples a run sees: group-wise validation splits and the mixed-source epoch order.

`split_by_group`: group keys (video / sequence ids) -> the set of keys held out for validation.
`MixedSampler`: sizes and weights of the concatenated sources -> per epoch a list of indices
into the concatenation, deterministic in (seed, epoch), sharded across ranks, resumable.
"""

from __future__ import annotations

import hashlib
from collections.abc import Iterable

import numpy as np
from torch.utils.data import Sampler


def group_hash(group: str, seed: int) -> float:
    """A stable number in [0, 1) for a group key: the same on every machine and Python run
    (Python's own hash() is salted per process)."""
    digest = hashlib.sha1(f"{seed}:{group}".encode()).digest()
    return int.from_bytes(digest[:8], "big") / 2.0**64


def split_by_group(groups: Iterable[str], val_fraction: float, seed: int = 0) -> set[str]:
    """The groups that go to validation: each group whose hash falls below val_fraction, so
    a group's side depends only on its own key (adding data or a limit never moves a group).
    With two or more groups, both sides are kept non-empty when 0 < val_fraction < 1."""
    unique = sorted(set(groups))
    if not 0.0 <= val_fraction <= 1.0:
        raise ValueError(f"val_fraction must lie in [0, 1], got {val_fraction}")
    val = {g for g in unique if group_hash(g, seed) < val_fraction}
    if len(unique) >= 2 and 0.0 < val_fraction < 1.0:
        ranked = sorted(unique, key=lambda g: group_hash(g, seed))
        if not val:
            val = {ranked[0]}
        elif len(val) == len(unique):
            val.discard(ranked[-1])
    return val


def _quotas(weights: np.ndarray, total: int) -> np.ndarray:
    """Split `total` draws by weight, exactly (largest remainder), so an epoch's mix is the
    configured one rather than a noisy multinomial draw."""
    share = weights / weights.sum() * total
    counts = np.floor(share).astype(np.int64)
    remainder = total - int(counts.sum())
    counts[np.argsort(-(share - counts), kind="stable")[:remainder]] += 1
    return counts


class MixedSampler(Sampler[int]):
    """Indices into the concatenation of sources (source i owns [offset_i, offset_i + size_i)).

    Each epoch draws `num_samples` indices (default: the sum of sizes), source i getting its
    weight's share; within a source without replacement while the share fits, else whole
    reshuffled passes plus a random remainder (oversampling a small source evenly). The mixed
    list is shuffled, padded to a multiple of world_size by repeating its start, and rank r
    takes entries r, r + world_size, ...: disjoint shards of one global order.

    Resume: `state_dict()` holds the epoch and the position inside this rank's shard;
    `load_state_dict()` then `set_epoch(same epoch)` continues exactly where it stopped.
    """

    def __init__(self, source_sizes: list[int], weights: list[float], num_samples: int | None, seed: int, rank: int = 0, world_size: int = 1):
        if len(source_sizes) != len(weights) or not source_sizes:
            raise ValueError(f"need one weight per source, got {len(source_sizes)} sizes and {len(weights)} weights")
        self.sizes = np.asarray(source_sizes, dtype=np.int64)
        self.weights = np.asarray(weights, dtype=np.float64)
        if (self.weights < 0).any() or self.weights.sum() <= 0:
            raise ValueError(f"weights must be >= 0 with a positive sum, got {list(weights)}")
        empty = [i for i, (n, w) in enumerate(zip(self.sizes, self.weights)) if n <= 0 and w > 0]
        if empty:
            raise ValueError(f"sources {empty} have a positive weight but no samples")
        if not 0 <= rank < world_size:
            raise ValueError(f"rank {rank} outside world_size {world_size}")
        self.num_samples = int(self.sizes.sum()) if num_samples is None else int(num_samples)
        if self.num_samples <= 0:
            raise ValueError(f"num_samples must be positive, got {num_samples}")
        self.offsets = np.concatenate([[0], np.cumsum(self.sizes)[:-1]])
        self.seed, self.rank, self.world_size = int(seed), int(rank), int(world_size)
        self.epoch = 0
        self.position = 0  # where the next iteration of this epoch starts in this rank's shard
        self._yielded = 0

    def global_order(self, epoch: int) -> np.ndarray:
        """The whole epoch's index list before sharding (padded to a multiple of world_size)."""
        rng = np.random.default_rng([self.seed, epoch])
        parts = []
        for offset, size, count in zip(self.offsets, self.sizes, _quotas(self.weights, self.num_samples)):
            passes, rest = divmod(int(count), int(size)) if size else (0, 0)
            drawn = [rng.permutation(size) for _ in range(passes)] + [rng.permutation(size)[:rest]]
            parts.append(offset + np.concatenate(drawn))
        order = rng.permutation(np.concatenate(parts))
        pad = -len(order) % self.world_size
        return np.concatenate([order, order[:pad]]) if pad else order

    def shard(self, epoch: int) -> np.ndarray:
        return self.global_order(epoch)[self.rank :: self.world_size]

    def __len__(self) -> int:
        return -(-self.num_samples // self.world_size)

    def __iter__(self):
        shard = self.shard(self.epoch)
        start, self.position = self.position, 0  # the next iteration starts the epoch afresh
        self._yielded = start
        for i in range(start, len(shard)):
            self._yielded = i + 1
            yield int(shard[i])

    def set_epoch(self, epoch: int) -> None:
        """Select the epoch; a position from skip() or load_state_dict() survives only when the
        epoch is the one it belongs to."""
        if epoch != self.epoch:
            self.position = self._yielded = 0
        self.epoch = int(epoch)

    def skip(self, n: int) -> None:
        """Start the next iteration of the current epoch n indices into this rank's shard."""
        if not 0 <= n <= len(self):
            raise ValueError(f"cannot skip {n} of {len(self)} indices")
        self.position = self._yielded = int(n)

    def _fingerprint(self) -> dict:
        return {"sizes": self.sizes.tolist(), "weights": self.weights.tolist(), "num_samples": self.num_samples, "seed": self.seed, "world_size": self.world_size}

    def state_dict(self, consumed: int | None = None) -> dict:
        """epoch and position (indices of this rank's shard already used). Pass `consumed`
        when a DataLoader prefetches (the sampler has then run ahead of training); without
        it, the count of indices yielded so far in this epoch is used."""
        return {"epoch": self.epoch, "position": self._yielded if consumed is None else int(consumed), **self._fingerprint()}

    def load_state_dict(self, state: dict) -> None:
        mine = self._fingerprint()
        changed = [k for k in mine if state.get(k) != mine[k]]
        if changed:
            raise ValueError(f"sampler state was saved with other {', '.join(changed)}: cannot resume the epoch exactly")
        self.epoch = int(state["epoch"])
        self.skip(int(state["position"]))
