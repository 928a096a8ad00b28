"""The rank-sharded batch sampler: every sample once per epoch, equal step counts."""

from __future__ import annotations

import pytest

from datamodules.errors import DataError
from datamodules.sampling import ShardedBatchSampler


def _epoch(n, b, world, epoch=0, seed=0, shuffle=True, even=True):
    out = []
    for rank in range(world):
        s = ShardedBatchSampler(n, b, shuffle, seed, rank, world, even)
        s.set_epoch(epoch)
        out.append(list(s))
        assert len(s) == len(out[-1])
    return out


@pytest.mark.parametrize(
    ("n", "b", "world"), [(10, 4, 1), (9, 4, 2), (11, 4, 2), (100, 7, 3), (64, 16, 4)]
)
def test_shards_cover_the_split_once_with_equal_step_counts(n, b, world):
    ranks = _epoch(n, b, world)
    seen = [i for batches in ranks for batch in batches for i in batch]
    assert sorted(seen) == list(range(n))  # the union is the split, nothing twice
    assert len({len(batches) for batches in ranks}) == 1  # every rank steps equally often
    sizes = [len(batch) for batches in ranks for batch in batches]
    assert max(sizes) <= b
    if world > 1:
        assert max(sizes) - min(sizes) <= 1


def test_one_device_batches_are_full_but_the_last():
    (batches,) = _epoch(10, 4, 1, shuffle=False)
    assert batches == [[0, 1, 2, 3], [4, 5, 6, 7], [8, 9]]


def test_order_is_seeded_and_changes_each_epoch():
    a, b = _epoch(50, 5, 2, epoch=0), _epoch(50, 5, 2, epoch=0)
    assert a == b
    assert _epoch(50, 5, 2, epoch=1) != a
    assert _epoch(50, 5, 2, epoch=0, seed=1) != a


def test_evaluation_shards_are_contiguous_blocks():
    ranks = _epoch(10, 3, 3, shuffle=False, even=False)
    assert ranks == [[[0, 1, 2], [3]], [[4, 5, 6]], [[7, 8, 9]]]


def test_too_few_samples_for_equal_steps_is_an_error():
    with pytest.raises(DataError, match="cannot give 4 ranks equal batch counts"):
        ShardedBatchSampler(3, 1, True, rank=0, world_size=4)
    with pytest.raises(DataError, match="rank 2 outside world size 2"):
        ShardedBatchSampler(10, 2, True, rank=2, world_size=2)
