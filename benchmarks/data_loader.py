"""Training samples per second from the episode store, with DataLoader workers, with and without augmentation.

Writes a synthetic dataset (Panda episodes, 3 cameras of 128 px, chains of 100 points) to a temporary folder,
then times batches of 32 at the default profile's sample layout (64 px input, T = 10). Prints `name: value` lines.
The loader must never be the bottleneck: at least 5x the model's training samples per second
(benchmarks/model_step.py) on the default profile.

`--paper` times the paper profile's layout instead: 3 cameras of 224 px, T = 20, chains of 100 points rendered
again from the joints (chain "full", as `vkt pretrain` samples them), and prints `paper_samples_per_second` with
2 workers (2 cores), `paper_samples_per_second_per_core` (that over the 2 cores) and, measured,
`paper_samples_per_second_one_worker`.

    .venv/bin/python benchmarks/data_loader.py [--workers 0 2] [--batches 20] [--paper]
"""

from __future__ import annotations

import argparse
import sys
import tempfile
import time
from pathlib import Path

from torch.utils.data import DataLoader, RandomSampler

from vkt_data import (
    AugmentConfig,
    ChainAugmentation,
    ChainSamples,
    EpisodeStore,
    InstructionTokens,
    SampleConfig,
    collate,
    write_episode,
)

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests"))
from conftest import synthetic_episode


def samples_per_second(dataset, workers: int, batches: int, batch_size: int = 32) -> float:
    sampler = RandomSampler(dataset, replacement=True, num_samples=(batches + 1) * batch_size)
    loader = DataLoader(dataset, batch_size=batch_size, sampler=sampler, num_workers=workers, collate_fn=collate)
    iterator = iter(loader)
    next(iterator)  # workers started, first batch out of the way
    start = time.perf_counter()
    for _ in range(batches):
        next(iterator)
    return batches * batch_size / (time.perf_counter() - start)


def paper_samples(root: str, episodes: int) -> ChainSamples:
    """The paper profile's samples (experiments/paper.yaml: 224 px renders, T=20, stride 1, N=100) of `episodes`
    synthetic episodes written into `root`."""
    for i in range(episodes):
        write_episode(root, i, synthetic_episode(seed=i, steps=60, cameras=3, size=224, n_points=100))
    config = SampleConfig(horizon=20, stride=1, image_size=224, n_points=100, chain="full")
    return ChainSamples(EpisodeStore(root), config, InstructionTokens())


def paper(batches: int, episodes: int, cores: int = 2) -> None:
    """The paper profile's samples on `cores` cores."""
    with tempfile.TemporaryDirectory() as root:
        dataset = paper_samples(root, episodes)
        print(f"paper_dataset_samples: {len(dataset)}")
        rate = samples_per_second(dataset, cores, batches)
        print(f"paper_samples_per_second: {rate:.1f}")
        print(f"paper_samples_per_second_per_core: {rate / cores:.1f}")
        print(f"paper_samples_per_second_one_worker: {samples_per_second(dataset, 1, batches):.1f}")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--workers", type=int, nargs="+", default=[0, 2])
    parser.add_argument("--batches", type=int, default=20)
    parser.add_argument("--episodes", type=int, default=6)
    parser.add_argument("--paper", action="store_true", help="the paper's layout: 224 px, 3 views, N=100, T=20")
    args = parser.parse_args()
    if args.paper:
        paper(args.batches, args.episodes)
        return
    with tempfile.TemporaryDirectory() as root:
        for i in range(args.episodes):
            write_episode(root, i, synthetic_episode(seed=i, steps=60, cameras=3, size=128, n_points=100))
        store, tokens = EpisodeStore(root), InstructionTokens()
        config = SampleConfig(horizon=10, stride=1, image_size=64)
        augment = ChainAugmentation(AugmentConfig())
        print(f"dataset_samples: {len(ChainSamples(store, config, tokens))}")
        for workers in args.workers:
            for name, aug in (("plain", None), ("augmented", augment)):
                dataset = ChainSamples(store, config, tokens, augment=aug)
                rate = samples_per_second(dataset, workers, args.batches)
                print(f"samples_per_second_{name}_workers{workers}: {rate:.0f}")


if __name__ == "__main__":
    main()
