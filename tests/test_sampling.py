"""Mixed-source sampling and group splits: determinism, weights, disjoint shards, exact resume."""

from __future__ import annotations

from collections import Counter

import numpy as np
import pytest
from torch.utils.data import DataLoader

from unified_net.data.sampling import MixedSampler, group_hash, split_by_group


def source_of(indices, sizes):
    bounds = np.cumsum(sizes)
    return np.searchsorted(bounds, np.asarray(indices), side="right")


def test_same_seed_and_epoch_same_order_other_epoch_differs():
    a = MixedSampler([50, 30], [1, 1], None, seed=3)
    b = MixedSampler([50, 30], [1, 1], None, seed=3)
    a.set_epoch(4)
    b.set_epoch(4)
    assert list(a) == list(b)
    b.set_epoch(5)
    assert list(a) != list(b)
    assert list(MixedSampler([50, 30], [1, 1], None, seed=4)) != list(MixedSampler([50, 30], [1, 1], None, seed=3))


def test_weights_set_the_mix_and_large_sources_are_not_repeated():
    sizes = [1000, 10, 200]
    s = MixedSampler(sizes, [2.0, 1.0, 1.0], 800, seed=0)
    order = list(s)
    counts = Counter(source_of(order, sizes).tolist())
    assert counts == {0: 400, 1: 200, 2: 200}
    big = [i for i in order if i < 1000]
    assert len(set(big)) == len(big)  # without replacement while the share fits
    small = Counter(i for i in order if 1000 <= i < 1010)
    assert set(small.values()) == {20}  # oversampled evenly: every image 20 times
    mixed = source_of(order[:100], sizes)
    assert len(set(mixed.tolist())) == 3  # interleaved, not source after source


def test_zero_weight_source_is_never_drawn_and_bad_weights_are_errors():
    order = list(MixedSampler([20, 20], [1.0, 0.0], None, seed=0))
    assert len(order) == 40 and max(order) < 20
    with pytest.raises(ValueError, match="one weight per source"):
        MixedSampler([10, 10], [1.0], None, seed=0)
    with pytest.raises(ValueError, match="positive weight but no samples"):
        MixedSampler([10, 0], [1.0, 1.0], None, seed=0)


@pytest.mark.parametrize("world_size", [2, 3])
def test_shards_are_disjoint_and_cover_the_epoch(world_size):
    sizes, total = [37, 10], 47  # weights = sizes: every sample exactly once per epoch
    shards = []
    for rank in range(world_size):
        s = MixedSampler(sizes, sizes, None, seed=9, rank=rank, world_size=world_size)
        s.set_epoch(2)
        shards.append(list(s))
        assert len(shards[-1]) == len(s)
    assert len({len(x) for x in shards}) == 1
    global_order = MixedSampler(sizes, sizes, None, seed=9).global_order(2)[:total]
    assert sorted(global_order.tolist()) == list(range(total))
    assert sum(map(len, shards)) - total == -total % world_size  # only the padding repeats
    merged = np.empty(len(shards[0]) * world_size, dtype=np.int64)
    for rank, shard in enumerate(shards):
        merged[rank::world_size] = shard
    np.testing.assert_array_equal(merged[:total], global_order)  # padding only repeats the start


def test_resume_mid_epoch_is_exact():
    full = MixedSampler([40, 25], [1, 3], 60, seed=1)
    full.set_epoch(1)
    expected = list(full)

    first = MixedSampler([40, 25], [1, 3], 60, seed=1)
    first.set_epoch(1)
    it = iter(first)
    seen = [next(it) for _ in range(17)]
    state = first.state_dict()
    assert state["epoch"] == 1 and state["position"] == 17

    resumed = MixedSampler([40, 25], [1, 3], 60, seed=1)
    resumed.load_state_dict(state)
    resumed.set_epoch(1)  # the training loop calls it again for the resumed epoch
    assert seen + list(resumed) == expected
    resumed.set_epoch(2)
    assert len(list(resumed)) == 60  # the next epoch starts from its beginning


def test_resume_with_a_prefetching_dataloader_uses_the_consumed_count():
    sampler = MixedSampler([30, 30], [1, 1], None, seed=2)
    loader = DataLoader(list(range(60)), batch_size=4, sampler=sampler)
    batches = iter(loader)
    consumed = [int(v) for _ in range(3) for v in next(batches)]
    state = sampler.state_dict(consumed=len(consumed))
    again = MixedSampler([30, 30], [1, 1], None, seed=2)
    again.load_state_dict(state)
    assert consumed + list(again) == list(MixedSampler([30, 30], [1, 1], None, seed=2))


def test_state_from_other_data_is_refused():
    state = MixedSampler([10, 10], [1, 1], None, seed=0).state_dict()
    with pytest.raises(ValueError, match="sizes"):
        MixedSampler([10, 11], [1, 1], None, seed=0).load_state_dict(state)


def test_split_by_group_is_stable_and_never_cuts_a_group():
    groups = [f"video{i}" for i in range(200)]
    val = split_by_group(groups, 0.2, seed=0)
    assert 0.1 < len(val) / len(groups) < 0.3
    assert split_by_group(groups + ["extra"], 0.2, seed=0) - {"extra"} == val  # adding data moves nothing
    assert split_by_group(groups, 0.2, seed=1) != val
    assert group_hash("video3", 0) == group_hash("video3", 0)
    few = split_by_group(["a", "b"], 0.01, seed=0)
    assert len(few) == 1  # both sides non-empty
    assert len(split_by_group(["a", "b", "c"], 0.999, seed=0)) == 2
