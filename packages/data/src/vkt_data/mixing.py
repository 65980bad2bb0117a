"""Multi-environment mixing: every sample of a batch is drawn from one of several datasets with given odds.

The paper's general agent sees samples of all environments in each mini-batch. Environments differ in their
number of views and action size; `collate` pads both and the batch carries masks, so mixed batches never fail.

A draw is a pair (index, position): the sample's index in the concatenated datasets and the draw's position in
the run's stream. A dataset with random draws of its own (view subsets, augmentation: `RandomSamples`) seeds them
from the position, so what a sample looks like depends only on the seed and where it falls in the stream, never
on a process's RNG: the same with or without loader workers, and the same after a resume, which restarts the
workers (and their RNGs) at the checkpoint's position.
"""

from __future__ import annotations

from collections.abc import Iterator, Sequence
from typing import Protocol, runtime_checkable

import numpy as np
from torch.utils.data import Dataset, Sampler


@runtime_checkable
class RandomSamples(Protocol):
    """A dataset whose samples have random draws: `draw(i, position)` is sample i, its draws seeded by the run's
    seed and the position."""

    def draw(self, i: int, position: int) -> object: ...


class Mixture(Dataset):
    """The mixed datasets, concatenated, read by (index, position) draws."""

    def __init__(self, datasets: Sequence[Dataset]):
        self.datasets = list(datasets)
        self.ends = np.cumsum([len(d) for d in self.datasets])

    def __len__(self) -> int:
        return int(self.ends[-1]) if len(self.ends) else 0

    def __getitem__(self, draw: tuple[int, int]) -> object:
        index, position = draw
        d = int(np.searchsorted(self.ends, index, side="right"))
        dataset, i = self.datasets[d], index - (int(self.ends[d - 1]) if d else 0)
        return dataset.draw(i, position) if isinstance(dataset, RandomSamples) else dataset[i]


class EnvironmentMixture(Sampler[tuple[int, int]]):
    """Draws (index into the concatenated datasets, position in the stream): dataset d with probability p_d,
    then a uniform sample of it.

    One stream for the whole run (num_samples: every draw of training), deterministic given the seed; with
    `world_size` > 1 each rank takes every world_size-th draw, so the ranks of a data-parallel run see disjoint
    samples of one common stream. `start` skips the first draws of the
    stream (without loading them), so a resumed run continues where the killed one stopped."""

    def __init__(
        self,
        sizes: Sequence[int],
        probabilities: Sequence[float],
        num_samples: int,
        seed: int = 0,
        rank: int = 0,
        world_size: int = 1,
    ):
        if len(sizes) != len(probabilities) or not sizes:
            raise ValueError(f"got {len(sizes)} datasets and {len(probabilities)} mixing probabilities")
        p = np.asarray(probabilities, dtype=np.float64)
        if (p < 0).any() or p.sum() <= 0:
            raise ValueError(f"mixing probabilities must be non-negative and not all zero, got {list(probabilities)}")
        if any(size <= 0 for size, q in zip(sizes, p, strict=True) if q > 0):
            raise ValueError(f"a dataset drawn with positive probability is empty: sizes {list(sizes)}")
        if not 0 <= rank < world_size:
            raise ValueError(f"rank {rank} is outside world_size {world_size}")
        self.sizes, self.probabilities = list(sizes), p / p.sum()
        self.offsets = np.concatenate([[0], np.cumsum(sizes)[:-1]])
        self.num_samples, self.seed, self.rank, self.world_size = num_samples, seed, rank, world_size
        self.start = 0

    def __len__(self) -> int:
        return len(range(self.start + self.rank, self.num_samples, self.world_size))

    def __iter__(self) -> Iterator[tuple[int, int]]:
        rng = np.random.default_rng(self.seed)
        datasets = rng.choice(len(self.sizes), size=self.num_samples, p=self.probabilities)
        within = np.floor(rng.random(self.num_samples) * np.asarray(self.sizes)[datasets]).astype(np.int64)
        indices = self.offsets[datasets] + within
        positions = range(self.start + self.rank, self.num_samples, self.world_size)
        return zip(indices[positions.start :: self.world_size].tolist(), positions, strict=True)


def mix(
    datasets: Sequence[Dataset], probabilities: Sequence[float], num_samples: int, seed: int = 0, **ranks
) -> tuple[Mixture, EnvironmentMixture]:
    """The mixed datasets and the sampler that draws from them; hand both to a DataLoader with `collate`."""
    sampler = EnvironmentMixture([len(d) for d in datasets], probabilities, num_samples, seed, **ranks)
    return Mixture(datasets), sampler
