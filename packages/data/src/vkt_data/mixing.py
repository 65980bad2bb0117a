"""Multi-environment mixing: every sample of a batch is drawn from one of several datasets with given odds.

The paper's general agent sees samples of all environments in each mini-batch. Environments differ in their
number of views and action size; `collate` pads both and the batch carries masks, so mixed batches never fail.
"""

from __future__ import annotations

from collections.abc import Iterator, Sequence

import numpy as np
from torch.utils.data import ConcatDataset, Dataset, Sampler


class EnvironmentMixture(Sampler[int]):
    """Indices into `ConcatDataset(datasets)`: dataset d with probability p_d, then a uniform sample of it.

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

    def __iter__(self) -> Iterator[int]:
        rng = np.random.default_rng(self.seed)
        datasets = rng.choice(len(self.sizes), size=self.num_samples, p=self.probabilities)
        within = np.floor(rng.random(self.num_samples) * np.asarray(self.sizes)[datasets]).astype(np.int64)
        indices = self.offsets[datasets] + within
        return iter(indices[self.start + self.rank :: self.world_size].tolist())


def mix(
    datasets: Sequence[Dataset], probabilities: Sequence[float], num_samples: int, seed: int = 0, **ranks
) -> tuple[ConcatDataset, EnvironmentMixture]:
    """The concatenated dataset and the sampler that mixes it; hand both to a DataLoader with `collate`."""
    sampler = EnvironmentMixture([len(d) for d in datasets], probabilities, num_samples, seed, **ranks)
    return ConcatDataset(datasets), sampler
