"""The epipolar consistency term: zero for projections of one 3D chain, in any point order; positive otherwise."""

from __future__ import annotations

import math
from dataclasses import replace

import torch

from helpers.views import project, two_views
from vkt_model import epipolar_consistency, fundamental_matrix, preset, training_loss


def test_fundamental_matrix_maps_corresponding_pixels_onto_epipolar_lines():
    K, w2c = two_views()
    F = fundamental_matrix(K[0], w2c[0], K[1], w2c[1])
    points = torch.rand(20, 3, dtype=torch.float64) - 0.5
    a = [
        torch.cat([(p + 1) * 64 / 2 - 0.5, torch.ones(20, 1, dtype=torch.float64)], -1)
        for p in (project(points, K[i], w2c[i], 64) for i in range(2))
    ]
    residual = torch.einsum("ni,ij,nj->n", a[1], F, a[0])
    assert residual.abs().max() < 1e-8


def test_consistent_views_score_zero_and_inconsistent_ones_do_not():
    size = 64
    K, w2c = two_views(size)
    points = torch.rand(3, 16, 3, dtype=torch.float64) * 0.6 - 0.3  # (T, N, 3)
    chains = torch.stack([project(points, K[i], w2c[i], size) for i in range(2)])  # (V, T, N, 2)
    chains[1] = chains[1][:, torch.randperm(16)]  # the predicted sets carry no correspondence
    chains = chains.unsqueeze(0).float()  # (1, V, T, N, 2)
    view_mask = torch.ones(1, 2, dtype=torch.bool)
    args = (view_mask, K.unsqueeze(0), w2c.unsqueeze(0), size, size)
    assert epipolar_consistency(chains, *args).item() < 1e-4
    moved = chains.clone()
    moved[:, 1] += torch.tensor([0.0, 0.2])  # shift view 1 down: off its epipolar lines
    assert epipolar_consistency(moved, *args).item() > 0.01
    one_view = epipolar_consistency(moved, torch.tensor([[True, False]]), *args[1:])
    assert one_view.item() == 0  # a single real view has nothing to agree with


def test_cameras_without_a_baseline_are_skipped():
    chains = torch.rand(1, 2, 2, 8, 2) * 2 - 1
    w2c = torch.eye(4).expand(1, 2, 4, 4)  # keypoint-only data: identity extrinsics
    value = epipolar_consistency(chains, torch.ones(1, 2, dtype=torch.bool), torch.eye(3).expand(1, 2, 3, 3), w2c, 8, 8)
    assert value.item() == 0 and not math.isnan(value.item())


def test_training_loss_adds_the_term_only_when_asked(batch_factory):
    config = preset("smoke")
    batch = batch_factory(config, batch_size=1, views=2)
    K, w2c = two_views(config.vision.image_size)
    batch = replace(batch, intrinsics=K.float().unsqueeze(0), world_to_camera=w2c.float().unsqueeze(0))
    from vkt_model import VisualKinematicsTransformer

    torch.manual_seed(0)
    model = VisualKinematicsTransformer(config)
    out = model(batch.images, batch.view_mask, batch.text_mask, text_tokens=batch.text_tokens)
    off, logs_off = training_loss(out, batch, config)
    weighted = config.replace(loss=replace(config.loss, consistency_weight=0.5))
    on, logs_on = training_loss(out, batch, weighted)
    assert "consistency" not in logs_off and logs_on["consistency"] > 0
    torch.testing.assert_close(on, off + 0.5 * logs_on["consistency"])
