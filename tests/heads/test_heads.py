"""Head fitting on a frozen backbone, data fractions, and a fitted policy acting in an environment."""

from __future__ import annotations

import numpy as np
import pytest
import torch
from torch.utils.data import Dataset

from helpers.toy_env import ToyReach, write_robot
from vkt_data import (
    ActionNormalisation,
    ChainSamples,
    EpisodeStore,
    InstructionTokens,
    SampleConfig,
    collate,
    write_episode,
)
from vkt_envs.evaluation import rollout
from vkt_heads import DeployedPolicy, DeployedVKT, ExecutionConfig, episode_fraction, paper_head
from vkt_heads.fitting import head_loss
from vkt_model import ConvActionHead, VisualKinematicsTransformer, preset
from vkt_train import TrainConfig, train


@pytest.fixture(scope="module")
def samples(tmp_path_factory, make_episode) -> ChainSamples:
    root = tmp_path_factory.mktemp("store")
    for i in range(4):
        write_episode(root, i, make_episode(seed=i, steps=8, cameras=2, size=32, n_points=16))
    config = SampleConfig(horizon=4, image_size=32)
    return ChainSamples(EpisodeStore(root), config, InstructionTokens())


UNIT3 = ActionNormalisation(((0.0, 0.0, 0.0),), ((1.0, 1.0, 1.0),))  # z units are action units


class TeacherActions(Dataset):
    """The samples, with actions replaced by what a hidden conv head makes of the frozen backbone's tokens."""

    def __init__(self, samples: ChainSamples, teacher: DeployedVKT):
        self.samples, self.targets = samples, []
        for i in range(len(samples)):
            batch = collate([samples[i]])
            with torch.no_grad():
                actions, _ = teacher(batch.images, batch.view_mask, batch.text_mask, batch.text_tokens)
            self.targets.append(actions[0])

    def __len__(self) -> int:
        return len(self.samples)

    def __getitem__(self, i):
        return dict(self.samples[i], actions=self.targets[i])


def test_head_fitting_learns_a_token_to_action_mapping_and_leaves_the_backbone_untouched(samples, tmp_path):
    torch.manual_seed(0)
    backbone = VisualKinematicsTransformer(preset("smoke"))
    frozen = {k: v.clone() for k, v in backbone.state_dict().items()}
    teacher = DeployedVKT(backbone, ConvActionHead(64, 3, hidden=16), UNIT3)
    for p in teacher.head.parameters():
        torch.nn.init.normal_(p, std=0.5)
    data = TeacherActions(samples, teacher)
    student = DeployedVKT(backbone, paper_head(64, 3, horizon=4), UNIT3)
    assert [n for n, p in student.named_parameters() if p.requires_grad] == [
        f"head.{n}" for n, _ in student.head.named_parameters()
    ]
    batch = collate([data[i] for i in range(len(data))])
    before = float(head_loss(student, batch)[0].detach())
    config = TrainConfig(steps=150, batch_size=16, lr=3e-3, warmup_steps=10, checkpoint_every=150, log_every=50)
    train(student, head_loss, [data], [1.0], config, tmp_path / "head", collate)
    after = float(head_loss(student, batch)[0].detach())
    assert after < 0.1 * before
    for name, value in backbone.state_dict().items():
        assert torch.equal(value, frozen[name]), f"the frozen backbone changed: {name}"


def test_the_deployment_head_has_the_papers_96k_parameters():
    """The paper: "about 96K (<0.1%)" at D = 512; two convs of kernel 3 along T, D -> 62 -> A, with 8-d actions."""
    head = paper_head(512, 8, horizon=20)
    count = sum(p.numel() for p in head.parameters())
    assert count == (512 * 3 + 1) * 62 + (62 * 3 + 1) * 8 == 96_790
    assert head(torch.zeros(2, 20, 512)).shape == (2, 20, 8)


def test_data_fraction_keeps_the_first_episodes(samples):
    assert len(episode_fraction(samples, 0.25)) == 8  # one episode of four, 8 steps
    assert len(episode_fraction(samples, 0.01)) == 8  # never less than one episode
    assert len(episode_fraction(samples, 1.0)) == len(samples)
    with pytest.raises(ValueError, match=r"data_fraction must lie in \(0, 1\]"):
        episode_fraction(samples, 0.0)


def test_a_fitted_policy_acts_in_an_environment(tmp_path):
    env = ToyReach(str(write_robot(tmp_path / "robot")))
    backbone = VisualKinematicsTransformer(preset("smoke"))
    model = DeployedVKT(backbone, paper_head(64, 2, horizon=4), ActionNormalisation(((0.0, 0.0),), ((1.0, 1.0),)))
    policy = DeployedPolicy(model, cameras=["top"], config=ExecutionConfig(execute=2))
    result = rollout(env, policy, seed=0, task="reach", max_steps=6)
    assert result.steps == 6
    chains = policy.predicted_chains()["top"]
    assert len(chains) == 4 and chains[0].pixels.shape == (16, 2) and (chains[0].width, chains[0].height) == (32, 32)
    observation = env.reset(1)
    policy.reset(observation.instruction)
    assert policy.act(observation).shape == (2, 2)
    ensembled = DeployedPolicy(model, cameras=["top"], config=ExecutionConfig(ensemble=True, ensemble_decay=0.5))
    ensembled.reset(observation.instruction)
    first = ensembled.act(observation)
    second = ensembled.act(observation)  # the same frame again: step 1 of the first and step 0 of the second
    predicted = ensembled.predict(observation)
    expected = (predicted[1] + np.exp(-0.5) * predicted[0]) / (1 + np.exp(-0.5))
    assert first.shape == (1, 2) and np.allclose(second[0], expected, atol=1e-5)


def test_deployed_bct_uses_its_own_head_and_undoes_the_normalisation():
    from vkt_heads import DeployedBCT

    backbone = VisualKinematicsTransformer(preset("smoke", variant="bct", action_dims=(3, 2)))
    normalisation = ActionNormalisation(mean=((0, 0, 0), (10.0, -5.0)), std=((1, 1, 1), (2.0, 4.0)))
    deployed = DeployedBCT(backbone, env_id=1, normalisation=normalisation)
    images, view_mask = torch.rand(1, 1, 3, 32, 32), torch.ones(1, 1, dtype=torch.bool)
    tokens = InstructionTokens()("push the button")[None]
    actions, out = deployed(images, view_mask, torch.ones_like(tokens, dtype=torch.bool), tokens)
    assert actions.shape == (1, 4, 2)
    torch.testing.assert_close(actions, out.actions[..., :2] * torch.tensor([2.0, 4.0]) + torch.tensor([10.0, -5.0]))
    with pytest.raises(ValueError, match="DeployedBCT needs a BCT network"):
        DeployedBCT(VisualKinematicsTransformer(preset("smoke")), 0, normalisation)


@pytest.mark.parametrize("name", ["paper", "default"])
def test_bcts_heads_are_the_size_of_the_deployment_head(name):
    """The paper: BCT shares VKT's architecture, the convolution head of each environment included."""
    config = preset(name)
    for action_dim in (7, 8, 14):  # Calvin and Meta-World's, the Kuka's, ALOHA's
        bct = ConvActionHead(config.dim, action_dim, config.action_head_hidden, config.action_head_kernel)  # vkt.py
        vkt = paper_head(config.dim, action_dim, config.horizon)
        assert sum(p.numel() for p in bct.parameters()) == sum(p.numel() for p in vkt.parameters())
