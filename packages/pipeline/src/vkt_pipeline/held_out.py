"""Held-out errors: offline numbers beside every success rate, measured on the validation split of each environment
(data/validation/<env>, recorded by `prepare` from seeds of their own; nothing trains on it).

- Action L1, every policy (VKT + head, BCT, the image-free reference): at `validation_steps` evenly spaced steps of
  each held-out episode, the mean |a - a*| over the T actions and their dimensions, both in the one normalisation
  every policy learns in: the z units of the environment's training actions (data/<env>, `ActionNormalisation`),
  whatever normalisation the policy itself carries.
- Chain EMD, every VKT backbone (the Chamfer and single-view ablations too): the forecast chains' EMD to the true
  future chains (the run's own chain and forecast targets), in pixels of the model's input image, per forecast step
  t = 0..T-1, averaged over the views that see a point of the chain; null (not measured) at a step of an episode
  whose chain no view saw.

Each episode is one value (the mean over its steps): the unit the tables' bootstrap resamples. A proxy, lower is
better, and not the paper's metric but on Open-X (Sec. 4.4: validation action L1).
"""

from __future__ import annotations

import logging
import math
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
import torch

from vkt_data import ActionNormalisation, Batch, ChainSamples, EpisodeStore, InstructionTokens, collate
from vkt_model.losses import emd_exact, resample_targets
from vkt_pipeline.entries import RunParams
from vkt_pipeline.metrics import ACTION_L1, CHAIN_EMD, curve
from vkt_pipeline.params import Params
from vkt_pipeline.workspace import data_dir, validation_dir

log = logging.getLogger(__name__)

BATCH = 32  # held-out samples per forward pass
Forward = Callable[[Batch], tuple]  # a batch -> (actions in the environment's units or None, chains or None)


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


def episode_means(episodes: np.ndarray, values: np.ndarray) -> list:
    """Per held-out episode (in index order), the mean of its steps' values (rows of `values`)."""
    return [np.nanmean(values[episodes == e], axis=0) for e in np.unique(episodes)]


@dataclass(frozen=True)
class HeldOutSamples:
    """The held-out samples of one environment in a run's sample layout: `validation_steps` evenly spaced steps of
    every episode of data/validation/<env>, each drawn as training draws it, without augmentation."""

    samples: ChainSamples
    chosen: list[int]  # indices of samples.index
    norm: ActionNormalisation  # the environment's (`normalisation`)

    @classmethod
    def of(cls, params: Params, env: str, run: RunParams, env_id: int = 0) -> HeldOutSamples:
        store = EpisodeStore(validation_dir(env))
        config = params.sample_config(env, run.chain, run.targets)
        samples = ChainSamples(store, config, InstructionTokens(), env_id=env_id)
        steps = params.environments[env].validation_steps
        kept = [set(held_out_steps(len(a), steps).tolist()) for a in samples.actions_per_episode]
        chosen = [i for i, (e, t) in enumerate(samples.index) if int(t) in kept[e]]
        return cls(samples, chosen, normalisation(env))

    def errors(self, forward: Forward, size: int) -> list[dict]:
        """Per held-out episode: its action L1 where `forward` predicts actions, its chains' EMD per forecast step
        (in pixels of a `size` input) where it forecasts chains. forward(batch) -> (actions in the environment's
        units, or None; chains, or None)."""
        l1, emd = [], []
        for start in range(0, len(self.chosen), BATCH):
            batch = collate([self.samples.draw(i, 0) for i in self.chosen[start : start + BATCH]])
            actions, chains = forward(batch)
            if actions is not None:
                a = batch.actions.shape[-1]
                gap = self.norm.normalise_actions(actions[..., :a], 0) - self.norm.normalise_actions(batch.actions, 0)
                l1.append(gap.abs().mean((1, 2)).double())
            if chains is not None:
                B, V, T = chains.shape[:3]
                per_set = chain_emd(chains.flatten(0, 2), batch.chains.flatten(0, 2),
                                    batch.chain_visible.flatten(0, 2), size).view(B, V, T)  # fmt: skip
                per_set[~batch.view_mask] = float("nan")
                emd.append(per_set.nanmean(1))  # (B, T): over the views that see the chain
        episodes = self.samples.index[self.chosen, 0]
        rows = [{"episode": int(e), "task": self.samples.store.attributes(int(e))["task"]} for e in np.unique(episodes)]
        if l1:
            for row, mean in zip(rows, episode_means(episodes, torch.cat(l1).numpy()), strict=True):
                row["action_l1"] = float(mean)
        if emd:
            for row, mean in zip(rows, episode_means(episodes, torch.cat(emd).numpy()), strict=True):
                row["chain_emd"] = [None if math.isnan(v) else float(v) for v in mean]  # per step; None: unseen
        return rows


def _has_split(env: str, stage: str) -> bool:
    """Whether data/validation/<env> exists; where it does not (data recorded by hand, or before the split existed;
    under DVC the stage depends on it), the learning curve leaves the environment out, saying so."""
    if validation_dir(env).is_dir():
        return True
    log.warning("%s: no held-out split %s (`vkt prepare %s` records it): its learning curve leaves %s out", stage,
                validation_dir(env), env, env)  # fmt: skip
    return False


def _measured(value: float | list) -> list[float]:
    """An episode's measured values of a field: its one number, or its forecast steps but those no view saw."""
    return [v for v in (value if isinstance(value, list) else [value]) if v is not None]


def _mean(rows: list[dict], key: str) -> float | None:
    """The mean over episodes of each episode's measured values of `key`; None (null in the learning curve's
    metrics.json: not measured) where no episode measured it."""
    values = [float(np.mean(measured)) for r in rows if key in r and (measured := _measured(r[key]))]
    return float(np.mean(values)) if values else None


def backbone_validation(params: Params, run_name: str) -> Callable[[torch.nn.Module], dict[str, float | None]]:
    """The held-out errors of a pretraining run's network, for its learning curve: on each of its environments
    with a validation split (imported datasets have none), VKT's chain EMD (pixels, the mean over forecast steps
    and episodes) or BCT's action L1 (z units)."""
    run = params.runs[run_name]
    held_out = {
        env: HeldOutSamples.of(params, env, run, i)
        for i, env in enumerate(run.envs)
        if env in params.environments and _has_split(env, f"pretrain {run_name}")
    }

    def validate(model: torch.nn.Module) -> dict[str, float | None]:
        values = {}
        for env, samples in held_out.items():
            env_id = samples.samples.env_id

            def forward(batch: Batch, env_id=env_id, samples=samples):
                ids = torch.full((len(batch.images),), env_id, dtype=torch.int64)
                out = model(*_on(model, batch), env_id=ids.to(next(model.parameters()).device))
                if out.actions is None:
                    return None, out.chains.cpu()
                return samples.norm.denormalise(out.actions.cpu(), 0), None

            rows = samples.errors(forward, model.config.vision.image_size)
            key = ACTION_L1 if run.variant == "bct" else CHAIN_EMD
            values[curve(key, env)] = _mean(rows, "action_l1" if run.variant == "bct" else "chain_emd")
        return values

    return validate


def head_validation(params: Params, policy_name: str) -> Callable[[torch.nn.Module], dict[str, float | None]] | None:
    """The held-out action L1 of a VKT policy's model (its backbone and the head being fitted), for the head's
    learning curve; None where its environment has no held-out split."""
    policy = params.policies[policy_name]
    if not _has_split(policy.env, f"fit-head {policy_name}"):
        return None
    held_out = HeldOutSamples.of(params, policy.env, params.runs[policy.backbone])

    def validate(model: torch.nn.Module) -> dict[str, float | None]:
        def forward(batch: Batch):
            actions, _ = model(*_on(model, batch))
            return actions.cpu(), None

        return {ACTION_L1: _mean(held_out.errors(forward, model.backbone.config.vision.image_size), "action_l1")}

    return validate


def _on(model: torch.nn.Module, batch: Batch) -> tuple[torch.Tensor, ...]:
    """The network's inputs of `batch` (images, view mask, text mask, text tokens) on the model's device."""
    device = next(model.parameters()).device
    return tuple(x.to(device) for x in (batch.images, batch.view_mask, batch.text_mask, batch.text_tokens))
