"""Pretraining VKT on chains and BCT on normalised actions, general (mixed environments) and specialized."""

from __future__ import annotations

import json

import pytest
import torch

from vkt_data import (
    ActionNormalisation,
    ChainSamples,
    EpisodeStore,
    InstructionTokens,
    SampleConfig,
    collate,
    write_episode,
)
from vkt_data.normalisation import NORMALISATION_FILE
from vkt_model import preset
from vkt_train import TrainConfig
from vkt_train.pretraining import pretrain


@pytest.fixture(scope="module")
def environments(tmp_path_factory, make_episode) -> list[ChainSamples]:
    """Two environments: three views and 8-d actions, one view and 5-d actions scaled by 100."""
    tokens, config = InstructionTokens(), SampleConfig(horizon=4, image_size=32)
    root = tmp_path_factory.mktemp("stores")
    for i in range(2):
        write_episode(root / "multi", i, make_episode(seed=i, steps=8, cameras=3, size=32, n_points=16))
        single = make_episode(seed=10 + i, steps=8, cameras=1, size=32, n_points=16, env="single")
        from dataclasses import replace

        write_episode(root / "single", i, replace(single, actions=100 * single.actions[:, :5]))
    return [
        ChainSamples(EpisodeStore(root / "multi"), config, tokens, env_id=0),
        ChainSamples(EpisodeStore(root / "single"), config, tokens, env_id=1),
    ]


TRAIN = TrainConfig(
    steps=40, batch_size=8, lr=1e-3, warmup_steps=5, checkpoint_every=20, log_every=10, keep_steps=(20,)
)


def test_general_vkt_pretraining_reduces_the_chain_loss_and_keeps_snapshots(environments, tmp_path):
    config = preset("smoke", n_points=16)
    model, result = pretrain(config, environments, [0.5, 0.5], TRAIN, tmp_path / "vkt")
    rows = json.loads((tmp_path / "vkt" / "metrics.json").read_text())
    assert rows[-1]["chain"] < rows[0]["chain"]
    assert {"chain_step_0", "chain_step_3"} <= set(rows[-1])
    kept = sorted(p.name for p in (tmp_path / "vkt" / "checkpoints").iterdir())
    assert kept == ["step_000020", "step_000040"]  # the step-20 backbone survives pruning (Fig. A2)
    assert result.steps == 40 and not hasattr(model, "action_heads")


def test_bct_learns_normalised_actions_through_one_head_per_environment(environments, tmp_path):
    config = preset("smoke", variant="bct", action_dims=(8, 5))
    model, _ = pretrain(config, environments, [0.5, 0.5], TRAIN, tmp_path / "bct")
    normalisation = ActionNormalisation.load(tmp_path / "bct")
    assert len(normalisation.mean[0]) == 8 and len(normalisation.mean[1]) == 5
    batch = collate([environments[1][i] for i in range(4)])
    z = normalisation.normalise(batch)
    assert abs(float(z.actions[:, :, :5].mean())) < 1.5  # the x100 environment is brought to unit scale
    back = normalisation.denormalise(z.actions[0], env_id=1)
    torch.testing.assert_close(back[:, :5], batch.actions[0, :, :5], atol=1e-3, rtol=1e-4)
    rows = json.loads((tmp_path / "bct" / "metrics.json").read_text())
    assert rows[-1]["action_l1"] < rows[0]["action_l1"]  # logged every 10 steps
    assert [h.action_dim for h in model.action_heads] == [8, 5]


def test_bct_action_sizes_must_match_the_data(environments, tmp_path):
    with pytest.raises(ValueError, match=r"action_dims \(7, 5\) must match the datasets' action sizes \(8, 5\)"):
        pretrain(preset("smoke", variant="bct", action_dims=(7, 5)), environments, [1, 1], TRAIN, tmp_path / "x")


def test_bct_loss_on_a_batch_of_only_the_narrower_environment(environments):
    from vkt_model import VisualKinematicsTransformer
    from vkt_train.pretraining import pretraining_loss

    config = preset("smoke", variant="bct", action_dims=(8, 5))
    batch = collate([environments[1][i] for i in range(3)])  # 5-d actions only; the heads pad to 8
    model = VisualKinematicsTransformer(config).eval()
    loss, logs = pretraining_loss(config)(model, batch)
    with torch.no_grad():
        out = model(batch.images, batch.view_mask, batch.text_mask, text_tokens=batch.text_tokens, env_id=batch.env_id)
    assert batch.actions.shape[-1] == 5 and out.actions.shape[-1] == 8
    # the L1 of the environment's own 5 dimensions: the 3 padded outputs are not part of the loss
    torch.testing.assert_close(loss.detach(), (out.actions[..., :5] - batch.actions).abs().mean())
    torch.testing.assert_close(logs["action_l1"], loss.detach())


def test_resuming_with_other_model_widths_is_refused(environments, tmp_path):
    short = TrainConfig(steps=2, batch_size=4, lr=1e-3, warmup_steps=1, checkpoint_every=1, log_every=1)
    pretrain(preset("smoke", n_points=16), environments, [0.5, 0.5], short, tmp_path / "vkt", stop_after=1)
    wider = preset("smoke", n_points=16, mlp_dim=256)
    with pytest.raises(ValueError, match=r"at step 1 was trained with model\.mlp_dim=128; the config now says "):
        pretrain(wider, environments, [0.5, 0.5], short, tmp_path / "vkt")
    _, result = pretrain(wider, environments, [0.5, 0.5], short, tmp_path / "vkt", fresh=True)
    assert result.steps == 2


def test_a_refused_bct_resume_keeps_the_runs_normalisation(environments, tmp_path):
    short = TrainConfig(steps=1, batch_size=4, lr=1e-3, warmup_steps=1, log_every=1)
    pretrain(preset("smoke", variant="bct", action_dims=(8, 5)), environments, [0.5, 0.5], short, tmp_path / "bct")
    saved = (tmp_path / "bct" / NORMALISATION_FILE).read_text()
    with pytest.raises(ValueError, match=r"model\.action_dims=\[8, 5\]; the config now says model\.action_dims=\[8\]"):
        pretrain(preset("smoke", variant="bct", action_dims=(8,)), environments[:1], [1.0], short, tmp_path / "bct")
    assert (tmp_path / "bct" / NORMALISATION_FILE).read_text() == saved
