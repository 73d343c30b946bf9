"""Which samples a run sees: group-wise validation splits and the mixed-source epoch order.

`split_by_group`: group keys (video / sequence ids) -> the set of keys held out for validation.
`MixedSampler`: sizes and weights of the concatenated sources -> per epoch a list of indices
into the concatenation, deterministic in (seed, epoch), sharded across ranks, resumable.
"""

from __future__ import annotations

import hashlib
from collections.abc import Iterable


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
