"""Batch samplers that shard a split across ranks without repeating or dropping a sample.

Under DDP every rank must run the same number of optimizer steps, and exact validation
metrics need every sample evaluated exactly once. PyTorch's ``DistributedSampler`` gets the
first by padding with repeated samples; here the training order is cut into
``ranks x batches`` nearly equal batches instead (sizes differ by at most one), dealt out
round-robin, so the union over ranks is the training set and nothing is seen twice.
"""

from __future__ import annotations

import math
from collections.abc import Callable

import numpy as np
from torch.utils.data import DataLoader, Sampler

from datamodules.errors import DataError


class ShardedBatchSampler(Sampler[list[int]]):
    """One rank's batches of ``range(n)``: a seeded permutation per epoch for training
    (``shuffle``), the natural order otherwise.

    Training (``even=True``): every rank gets the same number of batches. Evaluation
    (``even=False``): each rank takes a contiguous block of the samples, in batches of
    ``batch_size``; the counts may differ by one batch, which costs no collective.
    """

    def __init__(
        self,
        n: int,
        batch_size: int,
        shuffle: bool,
        seed: int = 0,
        rank: int = 0,
        world_size: int = 1,
        even: bool = True,
    ):
        if batch_size < 1:
            raise DataError(
                f"batch size {batch_size} < 1", "set data.config.loader.batch_size to at least 1"
            )
        if not 0 <= rank < world_size:
            raise DataError(f"rank {rank} outside world size {world_size}", "check the launcher")
        self.n, self.batch_size, self.shuffle, self.seed = n, batch_size, shuffle, seed
        self.rank, self.world_size, self.even = rank, world_size, even
        self.epoch = 0
        self._skip: tuple[int, int] | None = None  # (epoch, batches) still to skip on resume
        if even and world_size > 1 and n < self._rounds() * world_size:
            raise DataError(
                f"{n} training samples cannot give {world_size} ranks equal batch counts "
                f"at batch size {batch_size} without repeating samples",
                "use more data, fewer devices or a batch size of at least 2",
            )

    def set_epoch(self, epoch: int) -> None:
        """Called by Lightning at every epoch start: the permutation depends on it."""
        self.epoch = epoch

    def _rounds(self) -> int:
        return max(1, math.ceil(self.n / (self.batch_size * self.world_size)))

    def _order(self) -> np.ndarray:
        if not self.shuffle:
            return np.arange(self.n)
        return np.random.default_rng([self.seed, self.epoch]).permutation(self.n)

    def batches(self) -> list[np.ndarray]:
        order = self._order()
        if self.world_size == 1:
            return [order[i : i + self.batch_size] for i in range(0, self.n, self.batch_size)]
        if self.even:
            chunks = np.array_split(order, self._rounds() * self.world_size)
            return chunks[self.rank :: self.world_size]
        block = np.array_split(order, self.world_size)[self.rank]
        return [block[i : i + self.batch_size] for i in range(0, len(block), self.batch_size)]

    def resume(self, epoch: int, consumed: int) -> None:
        """Make the next pass over ``epoch`` start after its first ``consumed`` batches."""
        self._skip = (epoch, consumed)

    def __iter__(self):
        batches = self.batches()
        if self._skip is not None and self._skip[0] == self.epoch:
            batches = batches[self._skip[1] :]
            self._skip = None
        for b in batches:
            yield b.tolist()

    def __len__(self) -> int:
        if self.world_size == 1 or self.even:
            return math.ceil(self.n / self.batch_size) if self.world_size == 1 else self._rounds()
        return len(self.batches())


class ResumableLoader(DataLoader):
    """A DataLoader over a :class:`ShardedBatchSampler` whose position is part of every
    checkpoint (Lightning's ``state_dict``/``load_state_dict`` interface): a fit resumed
    mid-epoch skips the batches it already trained on, so it sees the same batches in the
    same order as a fit that never stopped. ``consumed`` says how many batches of the
    current epoch the training loop has trained on (not how many the loader prefetched)."""

    def __init__(self, *args, consumed: Callable[[], int], **kwargs):
        super().__init__(*args, **kwargs)
        self._consumed = consumed

    def state_dict(self) -> dict:
        return {"epoch": self.batch_sampler.epoch, "consumed": int(self._consumed())}

    def load_state_dict(self, state: dict) -> None:
        self.batch_sampler.set_epoch(state["epoch"])
        self.batch_sampler.resume(state["epoch"], state["consumed"])
