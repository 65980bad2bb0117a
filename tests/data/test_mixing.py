"""Mixing environments by probability, deterministically, across data-parallel ranks, into padded batches."""

from __future__ import annotations

import numpy as np
import pytest
import torch
from torch.utils.data import DataLoader

from vkt_data import ChainSamples, EpisodeStore, InstructionTokens, SampleConfig, collate, write_episode
from vkt_data.mixing import EnvironmentMixture, mix


def test_draws_follow_the_mixing_probabilities():
    sampler = EnvironmentMixture([100, 10, 1000], [0.5, 0.3, 0.2], num_samples=20000, seed=1)
    indices, positions = np.array(list(sampler)).T
    assert (positions == np.arange(20000)).all()
    shares = np.array([(indices < 100).mean(), ((indices >= 100) & (indices < 110)).mean(), (indices >= 110).mean()])
    np.testing.assert_allclose(shares, [0.5, 0.3, 0.2], atol=0.015)
    assert indices.max() < 1110 and len(set(indices[(indices >= 100) & (indices < 110)])) == 10


def test_same_seed_same_stream_and_ranks_split_it():
    full = list(EnvironmentMixture([5, 7], [1, 1], 40, seed=3))
    assert full == list(EnvironmentMixture([5, 7], [1, 1], 40, seed=3))
    halves = [list(EnvironmentMixture([5, 7], [1, 1], 40, seed=3, rank=r, world_size=2)) for r in (0, 1)]
    assert halves[0] == full[0::2] and halves[1] == full[1::2]  # (index, position): positions in the stream
    resumed = EnvironmentMixture([5, 7], [1, 1], 40, seed=3, rank=1, world_size=2)
    resumed.start = 10  # 10 draws of the common stream were consumed before the restart
    assert list(resumed) == full[11::2] and len(resumed) == 15 and next(iter(resumed))[1] == 11
    assert list(EnvironmentMixture([5, 7], [1, 1], 40, seed=4)) != full


def test_bad_mixtures_are_refused():
    with pytest.raises(ValueError, match="got 2 datasets and 1 mixing probabilities"):
        EnvironmentMixture([5, 7], [1.0], 10)
    with pytest.raises(ValueError, match="a dataset drawn with positive probability is empty"):
        EnvironmentMixture([5, 0], [0.5, 0.5], 10)


def test_mixed_batches_of_three_view_and_one_view_environments(tmp_path, make_episode):
    tokens, config = InstructionTokens(), SampleConfig(horizon=2, image_size=32)
    write_episode(tmp_path / "multi", 0, make_episode(seed=0, cameras=3))
    write_episode(tmp_path / "single", 0, make_episode(seed=1, cameras=1))
    datasets = [
        ChainSamples(EpisodeStore(tmp_path / "multi"), config, tokens, env_id=0),
        ChainSamples(EpisodeStore(tmp_path / "single"), config, tokens, env_id=1),
    ]
    dataset, sampler = mix(datasets, [0.5, 0.5], num_samples=32, seed=0)
    batches = list(DataLoader(dataset, batch_size=16, sampler=sampler, collate_fn=collate))
    assert len(batches) == 2
    for batch in batches:
        assert batch.images.shape[1] == 3
        assert (batch.view_mask.sum(1) == np.where(batch.env_id == 0, 3, 1)).all()
    assert {int(e) for b in batches for e in b.env_id} == {0, 1}


def test_a_samples_random_draws_follow_its_place_in_the_stream_not_the_process(tmp_path, make_episode):
    """View subsets and augmentation are seeded by the draw's position: a loader worker gives the samples the main
    process gives, and a stream restarted at a position (a resume, whose workers start afresh) continues it."""
    from vkt_data import AugmentConfig, ChainAugmentation

    write_episode(tmp_path / "multi", 0, make_episode(seed=0, cameras=3))
    config = SampleConfig(horizon=2, image_size=32, min_views=1)
    augment = ChainAugmentation(AugmentConfig())
    samples = ChainSamples(EpisodeStore(tmp_path / "multi"), config, InstructionTokens(), augment=augment, seed=3)

    def stream(workers: int, start: int = 0) -> list:
        dataset, sampler = mix([samples], [1.0], num_samples=24, seed=0)
        sampler.start = start
        loader = DataLoader(dataset, batch_size=4, sampler=sampler, collate_fn=collate, num_workers=workers)
        return [batch for batch in loader]

    inline, worker, resumed = stream(0), stream(1), stream(0, start=12)
    assert len({int(b.view_mask.sum()) for b in inline}) > 1  # the subsets do vary
    for a, b in zip(inline, worker, strict=True):
        assert torch.equal(a.images, b.images) and torch.equal(a.view_mask, b.view_mask)
    for a, b in zip(inline[3:], resumed, strict=True):
        assert torch.equal(a.images, b.images) and torch.equal(a.chains, b.chains)
