"""Held-out errors: offline numbers beside every success rate, measured on the validation split of each environment
(data/validation/<env>, recorded by `prepare` from seeds of their own; nothing trains on it).

- Action L1, every policy (VKT + head, BCT, the image-free reference): at `validation_steps` evenly spaced steps of
  each held-out episode, the mean |a - a*| over the T actions and their dimensions, both in the one normalisation
  every policy learns in: the z units of the environment's training actions (data/<env>, `ActionNormalisation`),
  whatever normalisation the policy itself carries.
- Chain EMD, every VKT backbone (the Chamfer and single-view ablations too): the forecast chains' EMD to the true
  future chains (the run's own chain and forecast targets), in pixels of the model's input image, per forecast step
  t = 0..T-1, averaged over the views that see a point of the chain.

Each episode is one value (the mean over its steps): the unit the tables' bootstrap resamples. A proxy, lower is
better, and not the paper's metric but on Open-X (Sec. 4.4: validation action L1).
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import torch

from vkt_baselines import load_image_free
from vkt_data import ActionNormalisation, ChainSamples, EpisodeStore, InstructionTokens, collate
from vkt_data.episode import instruction_at
from vkt_data.samples import action_steps
from vkt_model.losses import emd_exact, resample_targets
from vkt_pipeline.params import IMAGE_FREE, Params
from vkt_pipeline.policies import POLICY_FILE, build_model
from vkt_pipeline.stages.pretrain import sample_config
from vkt_pipeline.workspace import data_dir, validation_dir

BATCH = 32  # held-out samples per forward pass


def chain_emd(pred: torch.Tensor, target: torch.Tensor, visible: torch.Tensor, size: int) -> torch.Tensor:
    """EMD between each forecast set (K, N, 2) and its true set (K, M, 2), both in normalised image coordinates
    [-1, 1], in pixels of a `size` x `size` input: the true set's visible points resampled to N (as the training
    loss does), then the optimal assignment's mean distance. (K,); NaN where no true point is visible."""
    pixels = size / 2  # normalised units -> pixels of the model's input
    out = torch.full((len(pred),), float("nan"), dtype=torch.float64)
    seen = visible.any(-1)
    if seen.any():
        targets = resample_targets(target[seen].double(), visible[seen], pred.shape[1])
        out[seen] = emd_exact(pred[seen].double() * pixels, targets * pixels, threads=1)
    return out


def held_out_steps(length: int, count: int) -> np.ndarray:
    """`count` evenly spaced steps of an episode of `length` steps (all of them in a shorter one)."""
    return np.unique(np.linspace(0, length - 1, count).round().astype(np.int64))


def normalisation(env: str) -> ActionNormalisation:
    """The environment's action normalisation: the statistics of its training actions (data/<env>)."""
    store = EpisodeStore(data_dir(env))
    return ActionNormalisation.fit([[store.array(e, "actions").astype(np.float32) for e in range(len(store))]])


def _episode_means(episodes: np.ndarray, values: np.ndarray) -> list:
    """Per held-out episode (in index order), the mean of its steps' values (rows of `values`)."""
    return [np.nanmean(values[episodes == e], axis=0) for e in np.unique(episodes)]


def network_errors(params: Params, folder: Path, env: str, steps: int) -> dict:
    """A VKT or BCT policy (`folder`) on env's held-out episodes: per episode its action L1 and, for VKT, its
    chains' EMD per forecast step."""
    description = json.loads((folder / POLICY_FILE).read_text())
    run = params.runs[description["backbone"]]
    model = build_model(folder).eval()
    config = sample_config(params, env, run.chain, run.targets)
    store = EpisodeStore(validation_dir(env))
    samples = ChainSamples(store, config, InstructionTokens(), env_id=description["env_id"])
    kept = [set(held_out_steps(len(a), steps).tolist()) for a in samples.actions_per_episode]
    chosen = [i for i, (e, t) in enumerate(samples.index) if int(t) in kept[e]]
    norm, size = normalisation(env), model.backbone.config.vision.image_size
    l1, emd = [], []
    with torch.no_grad():
        for start in range(0, len(chosen), BATCH):
            batch = collate([samples.draw(i, 0) for i in chosen[start : start + BATCH]])
            actions, out = model(batch.images, batch.view_mask, batch.text_mask, batch.text_tokens)
            a = batch.actions.shape[-1]
            gap = norm.normalise_actions(actions[..., :a], 0) - norm.normalise_actions(batch.actions, 0)
            l1.append(gap.abs().mean((1, 2)).double())
            if out.chains is not None:
                B, V, T = out.chains.shape[:3]
                per_set = chain_emd(out.chains.flatten(0, 2), batch.chains.flatten(0, 2),
                                    batch.chain_visible.flatten(0, 2), size).view(B, V, T)  # fmt: skip
                per_set[~batch.view_mask] = float("nan")
                emd.append(per_set.nanmean(1))  # (B, T): over the views that see the chain
    episodes = samples.index[chosen, 0]
    rows = _rows(store, episodes, torch.cat(l1).numpy())
    if emd:
        for row, steps_emd in zip(rows, _episode_means(episodes, torch.cat(emd).numpy()), strict=True):
            row["chain_emd"] = [float(v) for v in steps_emd]
    return {"episodes": rows}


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
        for e, value in zip(np.unique(episodes), _episode_means(episodes, l1), strict=True)
    ]


def held_out_errors(params: Params, folder: Path, env: str) -> dict:
    """The held-out errors of one policy replicate (its policy folder) on environment `env`."""
    steps = params.environments[env].validation_steps
    description = json.loads((folder / POLICY_FILE).read_text())
    if description["method"] == IMAGE_FREE:
        return image_free_errors(folder, env, steps)
    return network_errors(params, folder, env, steps)
