"""VKT's shapes and view handling: any number of views, permutation, padding, single view, text padding, BCT."""

from __future__ import annotations

import pytest
import torch

from vkt_model import VisualKinematicsTransformer, preset, training_loss


def build(config, seed: int = 0) -> VisualKinematicsTransformer:
    torch.manual_seed(seed)
    return VisualKinematicsTransformer(config).eval()


def run(model, batch):
    return model(batch.images, batch.view_mask, batch.text_mask, text_tokens=batch.text_tokens, env_id=batch.env_id)


@pytest.mark.parametrize("views", [1, 2, 3])
def test_output_shapes(smoke, batch_factory, views):
    model = build(smoke)
    batch = batch_factory(smoke, batch_size=2, views=views)
    out = run(model, batch)
    T, N, D = smoke.horizon, smoke.n_points, smoke.dim
    assert out.chains.shape == (2, views, T, N, 2)
    assert out.kinematics_tokens.shape == (2, views, T, D)
    assert out.chains.abs().max() <= 1 and out.actions is None
    assert torch.isfinite(out.chains).all()


def test_permuting_views_permutes_outputs(smoke, batch_factory):
    model = build(smoke)
    batch = batch_factory(smoke, batch_size=2, views=3)
    perm = torch.tensor([2, 0, 1])
    out = run(model, batch)
    images, view_mask = batch.images[:, perm], batch.view_mask[:, perm]
    out_perm = model(images, view_mask, batch.text_mask, text_tokens=batch.text_tokens)
    torch.testing.assert_close(out_perm.chains, out.chains[:, perm], atol=1e-5, rtol=1e-5)
    torch.testing.assert_close(out_perm.kinematics_tokens, out.kinematics_tokens[:, perm], atol=1e-5, rtol=1e-5)


def test_views_see_each_other_in_vkt_and_not_in_single_view(smoke, batch_factory):
    batch = batch_factory(smoke, batch_size=1, views=2)
    changed = batch.images.clone()
    changed[:, 1] = torch.rand_like(changed[:, 1])
    for variant, coupled in [("vkt", True), ("single_view", False)]:
        model = build(smoke.replace(variant=variant))
        a = run(model, batch).chains[:, 0]
        b = model(changed, batch.view_mask, batch.text_mask, text_tokens=batch.text_tokens).chains[:, 0]
        assert (not torch.allclose(a, b, atol=1e-6)) == coupled, variant


def test_single_view_model_has_no_multi_view_layers(smoke):
    full = build(smoke).parameter_counts()["non_vision"]
    single = build(smoke.replace(variant="single_view"))
    assert not any("cross_view" in name for name, _ in single.named_parameters())
    assert single.parameter_counts()["non_vision"] < full


def test_mixed_view_counts_and_padded_views(smoke, batch_factory):
    """Sample 0 has 3 views, sample 1 only 2 (padded to 3): sample 1 must equal its own unpadded 2-view run."""
    model = build(smoke)
    batch = batch_factory(smoke, batch_size=2, views=3, real_views=[3, 2])
    out = run(model, batch)
    alone = model(batch.images[1:, :2], batch.view_mask[1:, :2], batch.text_mask[1:], text_tokens=batch.text_tokens[1:])
    torch.testing.assert_close(out.chains[1, :2], alone.chains[0], atol=1e-5, rtol=1e-5)
    assert out.chains[1, 2].abs().max() == 0 and out.kinematics_tokens[1, 2].abs().max() == 0
    # whatever the padded view holds does not reach the real ones
    noisy = batch.images.clone()
    noisy[1, 2] = torch.rand_like(noisy[1, 2])
    again = model(noisy, batch.view_mask, batch.text_mask, text_tokens=batch.text_tokens)
    torch.testing.assert_close(again.chains, out.chains, atol=1e-6, rtol=1e-6)
    # and a sample's outputs do not depend on the other samples of the batch
    first = model(batch.images[:1], batch.view_mask[:1], batch.text_mask[:1], text_tokens=batch.text_tokens[:1])
    torch.testing.assert_close(first.chains[0], out.chains[0], atol=1e-5, rtol=1e-5)


def test_text_padding_does_not_change_outputs(smoke, batch_factory):
    model = build(smoke)
    batch = batch_factory(smoke, batch_size=1, views=2, text_lengths=[4])
    out = run(model, batch)
    short = model(batch.images, batch.view_mask, batch.text_mask[:, :4], text_tokens=batch.text_tokens[:, :4])
    torch.testing.assert_close(out.chains, short.chains, atol=1e-5, rtol=1e-5)
    other_text = batch.text_tokens.clone()
    other_text[:, 0] = (other_text[:, 0] + 1) % 1000
    changed = model(batch.images, batch.view_mask, batch.text_mask, text_tokens=other_text)
    assert not torch.allclose(changed.chains, out.chains, atol=1e-6)  # the instruction is used


def test_precomputed_text_features_give_the_same_output(smoke, batch_factory):
    model = build(smoke)
    batch = batch_factory(smoke, batch_size=2, views=2)
    features = model.encode_text(batch.text_tokens, batch.text_mask)
    a = run(model, batch)
    b = model(batch.images, batch.view_mask, batch.text_mask, text_features=features)
    torch.testing.assert_close(a.chains, b.chains)


def test_every_sample_needs_a_real_view(smoke, batch_factory):
    model = build(smoke)
    batch = batch_factory(smoke, batch_size=1, views=2)
    with pytest.raises(ValueError, match="view_mask"):
        model(batch.images, torch.zeros_like(batch.view_mask), batch.text_mask, text_tokens=batch.text_tokens)


def test_bct_heads_per_environment(batch_factory):
    config = preset("smoke", variant="bct", action_dims=(3, 5))
    model = build(config).train()
    assert not hasattr(model, "point_head")
    batch = batch_factory(config, batch_size=3, views=2, real_views=[2, 1, 2], action_dims=[3, 5, 5])
    from dataclasses import replace

    batch = replace(batch, env_id=torch.tensor([0, 1, 1]))
    out = run(model, batch)
    assert out.chains is None and out.actions.shape == (3, config.horizon, 5)
    assert out.actions[0, :, 3:].abs().max() == 0  # env 0 has 3 action dimensions
    loss, logs = training_loss(out, batch, config)
    loss.backward()
    assert "action_l1" in logs
    for head in model.action_heads:
        assert head.conv1.weight.grad.abs().sum() > 0
    # the action is the mean of each real view's head output: sample 1 has one real view
    model.eval()
    out = run(model, batch)
    tokens = out.kinematics_tokens
    expected = model.action_heads[1](tokens[1:2, 0])[0]
    torch.testing.assert_close(out.actions[1], expected, atol=1e-5, rtol=1e-5)
    both = (model.action_heads[0](tokens[0:1, 0]) + model.action_heads[0](tokens[0:1, 1]))[0] / 2
    torch.testing.assert_close(out.actions[0, :, :3], both, atol=1e-5, rtol=1e-5)


def test_bct_needs_env_ids(batch_factory):
    config = preset("smoke", variant="bct", action_dims=(7,))
    model = build(config)
    batch = batch_factory(config, batch_size=1, views=1)
    with pytest.raises(ValueError, match="env_id"):
        model(batch.images, batch.view_mask, batch.text_mask, text_tokens=batch.text_tokens)
    with pytest.raises(ValueError, match="out of range"):
        model(batch.images, batch.view_mask, batch.text_mask, text_tokens=batch.text_tokens, env_id=torch.tensor([1]))


def test_full_vision_training_without_pretrained_weights(smoke, batch_factory):
    model = build(smoke).train()
    batch = batch_factory(smoke, batch_size=1, views=2)
    loss, logs = training_loss(run(model, batch), batch, smoke)
    loss.backward()
    assert set(logs) >= {"chain", "chain_step_0", f"chain_step_{smoke.horizon - 1}"}
    vision = dict(model.vision_encoder.named_parameters())
    assert all(p.grad is not None for p in vision.values())
    assert all(p.grad is None for p in model.text_encoder.parameters())  # text features are frozen


def test_nan_images_give_a_nan_loss(smoke, batch_factory):
    """The trainer stops on a non-finite loss (tests/train); here: masks never hide a NaN from the loss."""
    model = build(smoke).train()
    batch = batch_factory(smoke, batch_size=1, views=1)
    from dataclasses import replace

    broken = replace(batch, images=batch.images * float("nan"))
    loss, _ = training_loss(run(model, broken), broken, smoke)
    assert torch.isnan(loss)
