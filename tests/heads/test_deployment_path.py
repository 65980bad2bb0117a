"""The path from a demonstration to the action an environment receives, kept honest end to end.

A recorded toy episode goes through the store and the training samples; a policy built from those samples then
runs through the evaluator's own `rollout` (observation -> policy -> execution -> env.step), and the actions the
environment receives are compared with those the expert sent, step by step. First a perfect policy that returns
each sample's demonstrated future exactly (with chunks and with temporal ensembling, at a forecast stride of 2):
it must reproduce the demonstration exactly. Then VKT + head and BCT, each fitted on that one episode's frames:
the actions they send must lie within 0.06 rad per joint (mean L1) of the expert's, and within a quarter of what
always sending the mean action would miss by (about 0.26 rad here).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
import torch

from helpers.toy_env import StepExpert, ToyReach, write_robot
from vkt_chain import load_robot_spec
from vkt_data import ActionNormalisation, ChainSamples, EpisodeStore, InstructionTokens, SampleConfig, write_episode
from vkt_envs.evaluation import rollout
from vkt_envs.recording import rollout_expert
from vkt_heads import DeployedBCT, DeployedPolicy, DeployedVKT, ExecutionConfig, fit_head, paper_head
from vkt_heads.policy import ActionExecution
from vkt_model import preset
from vkt_train import TrainConfig
from vkt_train.pretraining import pretrain

SEED, TASK, HORIZON = 3, "reach", 4
EXECUTIONS = {"chunks of 3": ExecutionConfig(execute=3), "ensembled": ExecutionConfig(ensemble=True)}


class SentActions:
    """The environment, remembering every action it was sent."""

    def __init__(self, env):
        self.env, self.sent = env, []

    def __getattr__(self, name):
        return getattr(self.env, name)

    def step(self, action):
        self.sent.append(np.asarray(action, dtype=np.float64))
        return self.env.step(action)


@pytest.fixture(scope="module")
def recorded(tmp_path_factory):
    """One expert episode of the toy arm in a store, and the env it was recorded in."""
    root = tmp_path_factory.mktemp("deployment")
    env = ToyReach(str(write_robot(root / "robot")))
    chain = load_robot_spec(env.robot).chain()
    episode = rollout_expert(env, StepExpert, SEED, TASK, chain, n_points=16)
    assert episode.metadata["success"] and 10 <= episode.length < env.max_steps
    write_episode(root / "store", 0, episode)
    return env, EpisodeStore(root / "store"), root


def samples_of(store: EpisodeStore, stride: int) -> ChainSamples:
    config = SampleConfig(horizon=HORIZON, stride=stride, image_size=32, n_points=16)
    return ChainSamples(store, config, InstructionTokens())


class DemonstratedFuture:
    """A perfect policy: at step t, the T actions of the training sample of step t."""

    def __init__(self, samples: ChainSamples, config: ExecutionConfig):
        self.samples, self.execution = samples, ActionExecution(config)

    def reset(self, instruction: str) -> None:
        self.execution.reset()

    def act(self, observation) -> np.ndarray:
        i = int(np.flatnonzero(self.samples.index[:, 1] == observation.step)[0])
        return self.execution(self.samples[i]["actions"].numpy().astype(np.float64))


@pytest.mark.parametrize("execution", EXECUTIONS.values(), ids=EXECUTIONS.keys())
def test_a_policy_that_outputs_the_demonstrated_future_replays_the_demonstration_step_for_step(recorded, execution):
    env, store, _ = recorded
    demonstrated = store.array(0, "actions").astype(np.float64)
    logged = SentActions(env)
    result = rollout(logged, DemonstratedFuture(samples_of(store, stride=2), execution), SEED, TASK, env.max_steps)
    assert result.success and result.steps == len(demonstrated)
    np.testing.assert_allclose(np.stack(logged.sent), demonstrated, atol=1e-6)


def fitted_policies(store: EpisodeStore, root: Path) -> dict[str, torch.nn.Module]:
    """VKT (chains only) with a head fitted on its tokens, and BCT: both on the one episode's frames."""
    samples = samples_of(store, stride=2)
    action_dim = int(samples.actions_per_episode[0].shape[-1])
    # 500 steps: the chain loss first sits on a plateau (about 0.057, the image not yet used) that 300 steps left
    # for 4 of 8 initialisations of the smoke network, and 500 left for none of the slowest two of them
    train = TrainConfig(steps=500, batch_size=8, lr=2e-3, warmup_steps=20, checkpoint_every=500, log_every=50)
    vkt, _ = pretrain(preset("smoke"), [samples], [1.0], train, root / "vkt")
    torch.manual_seed(0)
    head = DeployedVKT(vkt, paper_head(vkt.config.dim, action_dim, HORIZON), ActionNormalisation.of([samples]))
    fit_head(head, [samples], TrainConfig(steps=300, batch_size=8, lr=3e-3, warmup_steps=20), root / "head")
    config = preset("smoke", variant="bct", action_dims=(action_dim,))
    bct, _ = pretrain(config, [samples], [1.0], train, root / "bct")
    return {"vkt": head, "bct": DeployedBCT(bct, 0, ActionNormalisation.load(root / "bct"))}


@pytest.fixture(scope="module")
def fitted(recorded):
    _, store, root = recorded
    return fitted_policies(store, root)


@pytest.mark.slow  # its fixture fits VKT + head and BCT on the episode: about a minute
@pytest.mark.parametrize("execution", EXECUTIONS.values(), ids=EXECUTIONS.keys())
@pytest.mark.parametrize("method", ["vkt", "bct"])
def test_a_policy_fitted_on_an_episode_reproduces_its_actions_through_the_evaluator(
    recorded, fitted, method, execution
):
    env, store, _ = recorded
    demonstrated = store.array(0, "actions").astype(np.float64)
    logged = SentActions(env)
    policy = DeployedPolicy(fitted[method], env.camera_names, config=execution)
    result = rollout(logged, policy, SEED, TASK, len(demonstrated))
    sent = np.stack(logged.sent)
    error = np.abs(sent - demonstrated[: len(sent)]).mean()
    spread = np.abs(demonstrated - demonstrated.mean(0)).mean()  # what always sending the mean action would cost
    assert error < 0.06 and error < spread / 4, f"{method}: L1 {error:.3f} rad per joint (mean action: {spread:.3f})"
    assert result.steps == len(sent)
