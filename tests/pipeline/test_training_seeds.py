"""A fitted head follows its training seed alone, not what ran before it in the process: `vkt control` runs every
stage in one process, and a training seed's replicate has to differ from the others by its seed."""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import torch
from safetensors.torch import load_file

from helpers.toy_env import GoalExpert, register_toy, toy_params
from vkt_data.store import write_episode
from vkt_envs.recording import expert_rollout, record_tasks
from vkt_envs.seeds import VALIDATION
from vkt_pipeline.params import Params
from vkt_pipeline.stages.fit_head import fit_head
from vkt_pipeline.stages.pretrain import pretrain
from vkt_pipeline.workspace import policy_dir
from vkt_train import latest_checkpoint


def test_a_head_fit_is_the_same_whatever_ran_before_it_and_another_seed_fits_another(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    env = register_toy(monkeypatch, tmp_path / "robot")()
    for index, episode in record_tasks(env, expert_rollout(GoalExpert), env.tasks, 2, seed=0, n_points=20):
        write_episode(Path("data/toy"), index, episode)
    for index, episode in record_tasks(
        env, expert_rollout(GoalExpert), env.tasks, 1, seed=0, n_points=20, seeds=VALIDATION
    ):
        write_episode(Path("data/validation/toy"), index, episode)  # the held-out split
    train = {"steps": 3, "batch_size": 4, "warmup_steps": 0, "checkpoint_every": 3, "log_every": 3}
    raw = toy_params({}, heads={"train": train})
    raw["pretrain"]["train"] = train
    raw["pretrain"]["runs"]["vkt_toy-seed1"] = {"variant": "vkt", "envs": ["toy"], "seed": 1}
    raw["policies"]["vkt-toy-seed1"] = {"backbone": "vkt_toy-seed1", "env": "toy"}
    (tmp_path / "params.yaml").write_text(json.dumps(raw))
    params = Params.parse(raw)
    for run in params.runs:
        pretrain(params, run)

    def head(policy: str, drawn_before: int) -> dict[str, torch.Tensor]:
        shutil.rmtree(policy_dir(policy), ignore_errors=True)
        torch.randn(drawn_before)  # what an earlier stage in the process consumed
        fit_head(params, policy)
        weights = load_file(latest_checkpoint(policy_dir(policy)) / "model.safetensors")
        return {name: w for name, w in weights.items() if name.startswith("head.")}

    first, again = head("vkt-toy", 0), head("vkt-toy", 1000)
    assert first and all(torch.equal(first[name], again[name]) for name in first)
    other = head("vkt-toy-seed1", 0)
    assert not all(torch.equal(first[name], other[name]) for name in first)
