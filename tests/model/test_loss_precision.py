"""The losses compute in float32 whatever autocast context their caller holds (the trainer's bf16 autocast on CUDA):
under CPU bf16 autocast, the loss and its gradient match float32's."""

from __future__ import annotations

import dataclasses

import pytest
import torch

from vkt_model import LossConfig, VKTConfig, chain_loss, training_loss
from vkt_model.vkt import VKTOutput


def chain_batch(samples: int = 64, steps: int = 4, n: int = 50, seed: int = 0):
    """Predictions near chain-like targets, (samples, 1 view, steps, n, 2), every point visible."""
    g = torch.Generator().manual_seed(seed)
    target = torch.rand(samples, 1, steps, n, 2, generator=g) * 1.6 - 0.8
    pred = target + 0.1 * torch.randn(target.shape, generator=g)
    return pred, target, torch.ones(target.shape[:4], dtype=torch.bool)


def loss_and_gradient(compute, pred: torch.Tensor, bf16: bool) -> tuple[float, torch.Tensor]:
    leaf = pred.clone().requires_grad_(True)
    with torch.autocast("cpu", dtype=torch.bfloat16, enabled=bf16):
        loss = compute(leaf)
    loss.backward()
    return loss.item(), leaf.grad.flatten()


def assert_bf16_matches_fp32(compute, pred: torch.Tensor) -> None:
    loss32, grad32 = loss_and_gradient(compute, pred, bf16=False)
    loss16, grad16 = loss_and_gradient(compute, pred, bf16=True)
    assert abs(loss16 - loss32) < 0.01 * abs(loss32), (loss16, loss32)
    assert torch.nn.functional.cosine_similarity(grad16, grad32, dim=0) > 0.99


@pytest.mark.parametrize(("backend", "p"), [("sinkhorn", 1), ("sinkhorn", 2), ("exact", 1), ("chamfer", 1), ("pot", 1)])
def test_chain_loss_under_bf16_autocast_matches_float32(backend, p):
    config = LossConfig(backend=backend, p=p)
    pred, target, visible = chain_batch(samples=64 if backend != "pot" else 8)
    assert_bf16_matches_fp32(lambda q: chain_loss(q, target, visible, config).loss, pred)


def test_chain_loss_under_bf16_autocast_gives_float32_for_bf16_predictions():
    """A network under autocast hands over bf16 predictions; the loss solves in float32 all the same."""
    pred, target, visible = chain_batch(samples=16)
    result = chain_loss(pred.bfloat16(), target, visible, LossConfig(backend="sinkhorn"))
    with torch.autocast("cpu", dtype=torch.bfloat16):
        under = chain_loss(pred.bfloat16(), target, visible, LossConfig(backend="sinkhorn"))
    assert under.loss.dtype == torch.float32 and under.per_step.dtype == torch.float32
    torch.testing.assert_close(under.loss, result.loss)


def output_for(pred_chains=None, actions=None) -> VKTOutput:
    return VKTOutput(kinematics_tokens=torch.zeros(0), chains=pred_chains, actions=actions)


def test_training_loss_under_bf16_autocast_matches_float32(batch_factory):
    """The model's real loss path: training_loss with the paper profile's Sinkhorn backend, and BCT's action loss."""
    config = VKTConfig(horizon=4, n_points=50, loss=LossConfig(backend="sinkhorn"))
    pred, target, visible = chain_batch(samples=32, steps=4)
    batch = dataclasses.replace(batch_factory(config, batch_size=32, views=1), chains=target, chain_visible=visible)
    assert_bf16_matches_fp32(lambda q: training_loss(output_for(pred_chains=q), batch, config)[0], pred)

    bct = VKTConfig(variant="bct", horizon=4, action_dims=(7,))
    actions = batch.actions + 0.1 * torch.randn(batch.actions.shape, generator=torch.Generator().manual_seed(1))
    assert_bf16_matches_fp32(lambda a: training_loss(output_for(actions=a), batch, bct)[0], actions)


def test_epipolar_consistency_under_bf16_autocast_matches_float32():
    from helpers.views import project, two_views
    from vkt_model import epipolar_consistency

    size = 64
    K, w2c = two_views(size)
    points = torch.rand(3, 16, 3, dtype=torch.float64, generator=torch.Generator().manual_seed(0)) * 0.6 - 0.3
    chains = torch.stack([project(points, K[i], w2c[i], size) for i in range(2)]).unsqueeze(0).float()
    chains = chains + 0.02 * torch.randn(chains.shape, generator=torch.Generator().manual_seed(1))
    view_mask = torch.ones(1, 2, dtype=torch.bool)
    term = lambda q: epipolar_consistency(q, view_mask, K.unsqueeze(0), w2c.unsqueeze(0), size, size)  # noqa: E731
    assert_bf16_matches_fp32(term, chains)
