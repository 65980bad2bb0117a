"""Fixtures for vkt_model: the smoke config and a factory of synthetic batches with known chains and padding."""

from __future__ import annotations

import pytest
import torch

from vkt_data.batch import Batch
from vkt_model import VKTConfig, preset


@pytest.fixture
def smoke() -> VKTConfig:
    return preset("smoke")


def polyline_chains(generator: torch.Generator, shape: tuple[int, ...], m: int) -> torch.Tensor:
    """(…, m, 2) points evenly spaced along random 3-segment polylines in [-0.8, 0.8]^2: chain-like targets."""
    corners = torch.rand(*shape, 4, 2, generator=generator) * 1.6 - 0.8  # (..., 4, 2)
    s = torch.linspace(0, 3, m)
    segment = s.floor().clamp(max=2).long()  # (m,)
    t = (s - segment).unsqueeze(-1)  # (m, 1)
    return corners[..., segment, :] * (1 - t) + corners[..., segment + 1, :] * t


def make_batch(
    config: VKTConfig,
    batch_size: int = 2,
    views: int = 2,
    real_views: list[int] | None = None,
    text_lengths: list[int] | None = None,
    m: int | None = None,
    action_dims: list[int] | None = None,
    seed: int = 0,
) -> Batch:
    """A Batch shaped for `config`; `real_views[b]` views of sample b are real, the rest padded (zeros, invisible)."""
    g = torch.Generator().manual_seed(seed)
    B, V, T = batch_size, views, config.horizon
    S, L = config.vision.image_size, 6
    m = m or config.n_points
    real_views = real_views or [V] * B
    text_lengths = text_lengths or [L] * B
    view_mask = torch.arange(V)[None, :] < torch.tensor(real_views)[:, None]  # (B, V)
    text_mask = torch.arange(L)[None, :] < torch.tensor(text_lengths)[:, None]  # (B, L)
    images = torch.rand(B, V, 3, S, S, generator=g) * view_mask[:, :, None, None, None]
    tokens = torch.randint(1, 1000, (B, L), generator=g) * text_mask
    chains = polyline_chains(g, (B, V, T), m) * view_mask[:, :, None, None, None]
    visible = view_mask[:, :, None, None].expand(B, V, T, m).clone()
    action_dims = action_dims or [7] * B
    A = max(action_dims)
    action_mask = torch.arange(A)[None, :] < torch.tensor(action_dims)[:, None]
    actions = torch.randn(B, T, A, generator=g) * action_mask[:, None, :]
    return Batch(
        images=images,
        view_mask=view_mask,
        text_tokens=tokens,
        text_mask=text_mask,
        chains=chains,
        chain_visible=visible,
        actions=actions,
        action_mask=action_mask,
        env_id=torch.zeros(B, dtype=torch.long),
        task_id=torch.zeros(B, dtype=torch.long),
    )


@pytest.fixture
def batch_factory():
    return make_batch
