"""A resumable, distributed-aware training order.

The order of an epoch is a permutation drawn from (seed, epoch), split across processes by rank. The
loader counts the batches it has handed out and saves that count in checkpoints (Lightning calls its
``state_dict``), so that a run resumed mid-epoch skips exactly the batches already trained on.
"""

from __future__ import annotations

import torch
from torch.utils.data import DataLoader, Sampler


def _rank_world() -> tuple[int, int]:
    if torch.distributed.is_available() and torch.distributed.is_initialized():
        return torch.distributed.get_rank(), torch.distributed.get_world_size()
    return 0, 1


class EpochSampler(Sampler[int]):
    """Shuffled indices of one epoch for this process; ``skip`` drops the first indices (resume)."""

    def __init__(self, n: int, seed: int, epoch: int = 0, shuffle: bool = True) -> None:
        self.n, self.seed, self.epoch, self.shuffle, self.skip = n, seed, epoch, shuffle, 0

    def _indices(self) -> list[int]:
        if self.shuffle:
            g = torch.Generator().manual_seed(self.seed * 100_003 + self.epoch)
            order = torch.randperm(self.n, generator=g).tolist()
        else:
            order = list(range(self.n))
        rank, world = _rank_world()
        per = len(order) // world if self.shuffle else -(-len(order) // world)
        return order[rank * per : (rank + 1) * per]

    def __iter__(self):
        return iter(self._indices()[self.skip :])

    def __len__(self) -> int:
        return len(self._indices()) - self.skip


class ResumableDataLoader(DataLoader):
    """A DataLoader over an ``EpochSampler`` whose position survives checkpoints."""

    def __init__(self, *args, **kwargs) -> None:
        super().__init__(*args, **kwargs)
        self._yielded = 0
        self._resume_batches = 0

    def __iter__(self):
        sampler: EpochSampler = self.sampler
        sampler.skip = self._resume_batches * self.batch_size
        self._yielded, self._resume_batches = self._resume_batches, 0
        for batch in super().__iter__():
            self._yielded += 1
            yield batch
        sampler.skip = 0

    def state_dict(self) -> dict:
        return {"epoch": self.sampler.epoch, "batches": self._yielded}

    def load_state_dict(self, state: dict) -> None:
        if state.get("epoch") == self.sampler.epoch:
            self._resume_batches = int(state["batches"])
