"""Demonstrations, held-out demonstrations and evaluations never share a layout: every seed that `prepare` (its
training episodes and its validation split) and `evaluate` would reset an environment with, for every profile and
environment, collected without simulating anything."""

from __future__ import annotations

from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest
import yaml

from vkt_core.interfaces import Observation, StepResult
from vkt_envs.aloha.env import AlohaTransferCube
from vkt_envs.calvin.env import CalvinEnv
from vkt_envs.kuka.env import KukaEnv
from vkt_envs.metaworld.env import MetaWorldSuite
from vkt_envs.registry import environment
from vkt_envs.seeds import ATTEMPTS, DEMONSTRATION, EVALUATION, VALIDATION, checked, episode_seed, evaluation_seed
from vkt_pipeline.params import Params, ParamsError
from vkt_pipeline.policies import POLICY_FILE
from vkt_pipeline.profiles import load_params, read_profile
from vkt_pipeline.stages import evaluate as evaluate_stage
from vkt_pipeline.stages.prepare import recorded_tasks
from vkt_pipeline.workspace import policy_dir

ROOT = Path(__file__).resolve().parents[2]
PROFILES = [  # complete parameter files (experiments/ also holds other settings)
    path
    for path in [ROOT / "params.yaml", *sorted((ROOT / "experiments").glob("*.yaml"))]
    if "profile" in yaml.safe_load(path.read_text())
]
ENV_TASKS = {env.name: env.tasks for env in (AlohaTransferCube, MetaWorldSuite, CalvinEnv, KukaEnv)}


def demonstration_seeds(params: Params, name: str, held_out: bool = False) -> set[int]:
    """Every seed `prepare` may record environment `name` from (`held_out`: its validation split), retries
    included: the one recorder's seeds (`episode_seed`) of each demonstration of each task it records."""
    settings = params.environments[name]
    tasks = recorded_tasks(settings, environment(settings.env), ENV_TASKS[settings.env])
    demos = settings.validation_demos_per_task if held_out else settings.demos_per_task
    indices = range(len(tasks) * demos)
    seeds = VALIDATION if held_out else DEMONSTRATION
    return {episode_seed(params.seed, i, a, seeds) for i in indices for a in range(ATTEMPTS)}


class ResetRecorder:
    """An environment that records the seed of every reset and ends every episode, failed, at its first step."""

    camera_names, max_steps = ("front",), 1

    def __init__(self, tasks):
        self.tasks, self.seeds = tuple(tasks), []
        self.observation = Observation({}, {}, np.zeros(1), "", 0)

    def reset(self, seed, task=None, *instruction):
        self.seeds.append(seed)
        return self.observation

    def step(self, action):
        return StepResult(self.observation, 0.0, True, False)

    def close(self):
        pass


class StandStill:
    def __init__(self, env):
        pass

    def reset(self, instruction):
        pass

    def act(self, observation):
        return np.zeros((1, 1))


def evaluation_seeds(params: Params, name: str, monkeypatch) -> set[int]:
    """Every seed the `evaluate` stage resets environment `name` with: the stage, `run_protocol` and the
    environment's protocol as they are, on a `ResetRecorder` with a policy that stands still."""
    settings = params.environments[name]
    env = ResetRecorder(ENV_TASKS[settings.env])
    monkeypatch.setattr(evaluate_stage, "EnvFactory", lambda *args: lambda: env)
    monkeypatch.setattr(evaluate_stage, "LoadPolicy", lambda *args: StandStill)
    monkeypatch.setattr(evaluate_stage, "held_out_errors", lambda *args: {"episodes": []})  # no network to measure
    policy = next(p for p in [*params.policies, *params.image_free_policies] if params.policy_env(p) == name)
    policy_dir(policy).mkdir(parents=True, exist_ok=True)
    (policy_dir(policy) / POLICY_FILE).write_text("{}")
    evaluate_stage.evaluate(params, policy, workers=1)
    return set(env.seeds)


@pytest.mark.parametrize("path", PROFILES, ids=lambda p: p.name)
def test_no_evaluation_starts_from_a_demonstration_layout(path, tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    params = replace(load_params(path), device="cpu")  # the paper's cuda: this test's stage runs no network
    for name in params.environments:
        if params.environments[name].env == "calvin_d":  # CALVIN's own: its training split, its sequences, no seed
            continue
        demos = demonstration_seeds(params, name)
        evals = evaluation_seeds(params, name, monkeypatch)
        assert demos and evals
        held_out = demonstration_seeds(params, name, held_out=True)
        assert max(demos) < min(evals), f"{path.name}: {name} evaluates on seeds its demonstrations use"
        assert DEMONSTRATION.start <= min(demos) and max(evals) < EVALUATION.stop
        assert held_out and not held_out & (demos | evals), f"{path.name}: {name}'s validation split shares seeds"
        assert min(held_out) >= VALIDATION.start and max(held_out) < VALIDATION.stop


def test_a_seed_outside_its_range_is_refused():
    assert checked(np.int64(7), DEMONSTRATION) == 7 and evaluation_seed(EVALUATION.start) == EVALUATION.start
    with pytest.raises(ValueError, match=r"demonstration seed 1073741834 is outside \[0, 1073741824\)"):
        episode_seed(EVALUATION.start - 3 * ATTEMPTS + 10, 3, 0)  # a demonstration would reach the evaluation range
    with pytest.raises(ValueError, match=r"validation seed 4294967296 is outside \[2147483648, 4294967296\)"):
        episode_seed(VALIDATION.stop - VALIDATION.start, 0, 0, seeds=VALIDATION)  # past the end of the range
    with pytest.raises(ValueError, match=r"attempt in \[0, 10\)"):
        episode_seed(0, 0, ATTEMPTS)  # the next index's first seed
    with pytest.raises(ValueError, match=r"evaluation seed 1000 is outside \[1073741824, 2147483648\)"):
        evaluation_seed(1000)
    raw = read_profile(ROOT / "experiments" / "paper.yaml")
    raw["environments"]["kuka"]["eval_start_seed"] = 1000  # the old default: the layout of a demonstration
    with pytest.raises(ParamsError, match=r"environments\.kuka\.eval_start_seed: expected an evaluation seed"):
        Params.parse(raw)
