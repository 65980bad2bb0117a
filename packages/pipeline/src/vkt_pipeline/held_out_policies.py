"""Held-out errors of a deployed policy (`vkt_pipeline.held_out` says what they are): a VKT or BCT policy's action
L1 and VKT's chain EMD per forecast step, an image-free replicate's action L1, per held-out episode. The evaluate
stages write them to results/eval/<policy>/held_out.json."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import torch

from vkt_baselines import load_image_free
from vkt_core.records import read_record
from vkt_data import Batch, EpisodeStore
from vkt_data.episode import instruction_at
from vkt_data.samples import action_steps
from vkt_pipeline.held_out import Forward, HeldOutSamples, episode_means, held_out_steps, normalisation
from vkt_pipeline.params import IMAGE_FREE, Params
from vkt_pipeline.policies import POLICY_FILE, build_model
from vkt_pipeline.workspace import validation_dir


def network_errors(params: Params, folder: Path, env: str) -> dict:
    """A VKT or BCT policy (`folder`) on env's held-out episodes: per episode its action L1 and, for VKT, its
    chains' EMD per forecast step."""
    description = read_record(folder / POLICY_FILE)
    model = build_model(folder).eval()
    held_out = HeldOutSamples.of(params, env, params.runs[description["backbone"]], description["env_id"])
    with torch.no_grad():
        rows = held_out.errors(_deployed(model), model.backbone.config.vision.image_size)
    return {"episodes": rows}


def _deployed(model) -> Forward:
    """A deployed network's forward: its actions (the environment's units) and its forecast chains."""

    def forward(batch: Batch):
        actions, out = model(batch.images, batch.view_mask, batch.text_mask, batch.text_tokens)
        return actions, out.chains

    return forward


def image_free_errors(folder: Path, env: str, steps: int) -> dict:
    """An image-free replicate (`folder`) on env's held-out episodes: per episode its action L1."""
    model = load_image_free(folder).eval()
    store, norm = EpisodeStore(validation_dir(env)), normalisation(env)
    episodes, l1 = [], []
    with torch.no_grad():
        for e in range(len(store)):
            attrs = store.attributes(e)
            joints = torch.from_numpy(store.array(e, "joint_positions").astype(np.float32))
            actions = torch.from_numpy(store.array(e, "actions").astype(np.float32))
            for t in held_out_steps(len(actions), steps):
                text = instruction_at(attrs["segments"], attrs["instruction"], int(t))
                ids = torch.tensor([model.instruction_id(text)])
                predicted = model(joints[t][None], ids)[0]
                target = actions[action_steps(int(t), len(actions), model.config.horizon)]
                gap = norm.normalise_actions(predicted, 0) - norm.normalise_actions(target, 0)
                episodes.append(e)
                l1.append(float(gap.abs().mean()))
    return {"episodes": _rows(store, np.asarray(episodes), np.asarray(l1))}


def _rows(store: EpisodeStore, episodes: np.ndarray, l1: np.ndarray) -> list[dict]:
    return [
        {"episode": int(e), "task": store.attributes(int(e))["task"], "action_l1": float(value)}
        for e, value in zip(np.unique(episodes), episode_means(episodes, l1), strict=True)
    ]


def held_out_errors(params: Params, folder: Path, env: str) -> dict:
    """The held-out errors of one policy replicate (its policy folder) on environment `env`."""
    description = read_record(folder / POLICY_FILE)
    if description["method"] == IMAGE_FREE:
        return image_free_errors(folder, env, params.environments[env].validation_steps)
    return network_errors(params, folder, env)
