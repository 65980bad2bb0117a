"""`prepare` records an environment through the one recorder: with the environment's own demonstrations where
its registry entry has them and `recording` is `environment` (the default), with its scripted expert where
`recording` is `per_task` or the entry has none."""

from __future__ import annotations

import dataclasses
import sys

import pytest

from helpers.toy_env import GoalExpert, register_toy, toy_params
from vkt_data.store import EpisodeStore
from vkt_envs.recording import record_tasks, rollout_expert
from vkt_envs.seeds import ATTEMPTS, DEMONSTRATION, VALIDATION
from vkt_pipeline.params import Params
from vkt_pipeline.stages.prepare import prepare
from vkt_pipeline.workspace import data_dir, validation_dir


def own_rollout(env, seed, task, chain, n_points):
    """The toy's own demonstration: the expert's, marked as the environment's."""
    episode = rollout_expert(env, GoalExpert, seed, task, chain, n_points)
    return dataclasses.replace(episode, metadata={**episode.metadata, "own": True})


def record_dataset(env, tasks=(), demos_per_task=1, seed=0, n_points=100, skip=0, seeds=DEMONSTRATION):
    yield from record_tasks(env, own_rollout, tasks, demos_per_task, seed, n_points, skip, seeds)


@pytest.mark.parametrize("own", [False, True], ids=["expert", "own"])
@pytest.mark.parametrize("recording", ["environment", "per_task"])
def test_prepare_records_with_the_environments_own_demonstrations_or_its_expert(own, recording, tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    register_toy(monkeypatch, tmp_path / "robot")
    if own:
        module = sys.modules["toy_registry"]
        monkeypatch.setattr(
            module, "ENVIRONMENT", dataclasses.replace(module.ENVIRONMENT, record_dataset=record_dataset)
        )
    params = Params.parse(toy_params({"demos_per_task": 2, "validation_demos_per_task": 1, "recording": recording}))
    assert prepare(params, "toy") == 4  # 2 tasks x 2
    training, held_out = list(EpisodeStore(data_dir("toy"))), list(EpisodeStore(validation_dir("toy")))
    expected = own and recording == "environment"
    assert [e.metadata.get("own", False) for e in training + held_out] == [expected] * 6
    assert [(e.task, e.metadata["seed"]) for e in training] == [
        ("reach", 0), ("reach", ATTEMPTS), ("fold", 2 * ATTEMPTS), ("fold", 3 * ATTEMPTS)
    ]  # fmt: skip
    assert [e.metadata["seed"] for e in held_out] == [VALIDATION.start, VALIDATION.start + ATTEMPTS]
