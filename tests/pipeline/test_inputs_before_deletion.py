"""A stage checks its inputs before it deletes what an earlier run of it left: `--fresh` with an unusable input
fails naming the input, and the old output is still there."""

from __future__ import annotations

import json
import logging
from pathlib import Path

import pytest
import torch
from safetensors.torch import load_file, save_file

from helpers.toy_env import GoalExpert, register_toy, toy_params
from vkt_data.store import write_episode
from vkt_envs.recording import expert_rollout, record_tasks
from vkt_pipeline.cli import main
from vkt_pipeline.params import Params
from vkt_pipeline.stages.fit_head import fit_head
from vkt_pipeline.stages.pretrain import pretrain
from vkt_pipeline.workspace import policy_dir, pretrain_dir
from vkt_train import latest_checkpoint


def test_fit_head_fresh_on_a_backbone_with_non_finite_weights_deletes_nothing(tmp_path, monkeypatch, caplog):
    """It deleted the old policy, then failed at step 0 without naming the checkpoint."""
    monkeypatch.chdir(tmp_path)
    env = register_toy(monkeypatch, tmp_path / "robot")()
    for index, episode in record_tasks(env, expert_rollout(GoalExpert), env.tasks, 2, seed=0, n_points=20):
        write_episode(Path("data/toy"), index, episode)
    train = {"steps": 3, "batch_size": 4, "warmup_steps": 0, "checkpoint_every": 3, "log_every": 3}
    raw = toy_params({}, heads={"train": train})
    raw["pretrain"]["train"] = train
    (tmp_path / "params.yaml").write_text(json.dumps(raw))
    params = Params.parse(raw)
    pretrain(params, "vkt_toy")
    fit_head(params, "vkt-toy")
    policy = sorted(p.relative_to(policy_dir("vkt-toy")) for p in policy_dir("vkt-toy").rglob("*"))
    weights = latest_checkpoint(pretrain_dir("vkt_toy")) / "model.safetensors"
    tensors = load_file(weights)
    name = sorted(tensors)[0]
    tensors[name] = torch.full_like(tensors[name], float("nan"))
    save_file(tensors, weights)
    with caplog.at_level(logging.ERROR, logger="vkt"), pytest.raises(SystemExit) as exit_:
        main(["fit-head", "vkt-toy", "--fresh"])
    assert exit_.value.code == 2
    assert f"vkt fit-head: {weights} holds non-finite weights: {name}" in caplog.text
    assert sorted(p.relative_to(policy_dir("vkt-toy")) for p in policy_dir("vkt-toy").rglob("*")) == policy
