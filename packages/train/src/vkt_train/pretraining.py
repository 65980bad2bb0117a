"""What is pretrained: VKT on chains only (EMD), BCT on actions only (per-environment heads), general or
specialized by the datasets it is given.

General pretraining mixes every environment in each batch; specialized pretraining sees one. VKT never sees an
action. BCT needs what the paper calls the manual engineering that VKT avoids; here that is exactly:
  1. one conv head per environment (its own action size), chosen by the sample's environment id;
  2. per-environment, per-dimension action normalisation: z = (a - mean) / std with the mean and standard
     deviation of that environment's recorded actions (std floored at 1e-3 so constant dimensions, such as a
     gripper that never moves, stay finite), saved beside the run (`action_normalisation.json`) and undone at
     deployment. Without it, ALOHA's joint radians, Meta-World's metres and the binary grippers would weigh
     arbitrarily in one L1 loss.
"""

from __future__ import annotations

import json
from collections.abc import Sequence
from dataclasses import asdict, dataclass, replace
from pathlib import Path

import numpy as np
import torch

from vkt_data import Batch, ChainSamples, collate
from vkt_model import VisualKinematicsTransformer, VKTConfig, training_loss
from vkt_train.config import TrainConfig
from vkt_train.trainer import TrainResult, train

NORMALISATION_FILE = "action_normalisation.json"


@dataclass(frozen=True)
class ActionNormalisation:
    """Per-environment mean and std of every action dimension (BCT only)."""

    mean: tuple[tuple[float, ...], ...]  # indexed by env_id
    std: tuple[tuple[float, ...], ...]

    @classmethod
    def fit(cls, datasets: Sequence[ChainSamples]) -> ActionNormalisation:
        means, stds = [], []
        for dataset in sorted(datasets, key=lambda d: d.env_id):
            actions = np.concatenate(dataset.actions_per_episode)  # (steps, A)
            means.append(tuple(actions.mean(0).tolist()))
            stds.append(tuple(np.maximum(actions.std(0), 1e-3).tolist()))
        return cls(tuple(means), tuple(stds))

    def _tables(self, width: int, like: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """(environments, width) mean and std, padded with 0 and 1 (a batch may hold fewer dimensions)."""
        full = max(width, *(len(m) for m in self.mean))
        mean = torch.zeros(len(self.mean), full, dtype=like.dtype, device=like.device)
        std = torch.ones_like(mean)
        for env, (m, s) in enumerate(zip(self.mean, self.std, strict=True)):
            mean[env, : len(m)], std[env, : len(s)] = torch.tensor(m), torch.tensor(s)
        return mean[:, :width], std[:, :width]

    def normalise(self, batch: Batch) -> Batch:
        mean, std = self._tables(batch.actions.shape[-1], batch.actions)
        z = (batch.actions - mean[batch.env_id, None]) / std[batch.env_id, None]
        return replace(batch, actions=z * batch.action_mask[:, None])

    def denormalise(self, actions: torch.Tensor, env_id: int) -> torch.Tensor:
        mean, std = self._tables(actions.shape[-1], actions)
        return actions * std[env_id] + mean[env_id]

    def save(self, run: Path) -> None:
        run.mkdir(parents=True, exist_ok=True)
        (run / NORMALISATION_FILE).write_text(json.dumps(asdict(self)))

    @classmethod
    def load(cls, run: Path) -> ActionNormalisation:
        values = json.loads((Path(run) / NORMALISATION_FILE).read_text())
        return cls(tuple(map(tuple, values["mean"])), tuple(map(tuple, values["std"])))


def pretraining_loss(config: VKTConfig, normalisation: ActionNormalisation | None = None):
    def loss_fn(model, batch: Batch):
        if normalisation is not None:
            batch = normalisation.normalise(batch)
        out = model(batch.images, batch.view_mask, batch.text_mask, text_tokens=batch.text_tokens, env_id=batch.env_id)
        return training_loss(out, batch, config)

    return loss_fn


def pretrain(
    config: VKTConfig,
    datasets: Sequence[ChainSamples],
    probabilities: Sequence[float],
    train_config: TrainConfig,
    run: str | Path,
    record: dict | None = None,
    stop_after: int | None = None,
) -> tuple[VisualKinematicsTransformer, TrainResult]:
    """Build the network from `config` (seeded by the train config), train it, return it with the result."""
    run = Path(run)
    env_ids = sorted(d.env_id for d in datasets)
    if env_ids != list(range(len(datasets))):
        raise ValueError(f"datasets must carry env_id 0..{len(datasets) - 1} (one each), got {env_ids}")
    normalisation = None
    if config.variant == "bct":
        sizes = tuple(d.actions_per_episode[0].shape[-1] for d in sorted(datasets, key=lambda d: d.env_id))
        if config.action_dims != sizes:
            raise ValueError(
                f"VKTConfig.action_dims {config.action_dims} must match the datasets' action sizes {sizes}"
            )
        normalisation = ActionNormalisation.fit(datasets)
        normalisation.save(run)
    torch.manual_seed(train_config.seed)
    model = VisualKinematicsTransformer(config)
    result = train(
        model,
        pretraining_loss(config, normalisation),
        datasets,
        probabilities,
        train_config,
        run,
        collate,
        record={"model": asdict(config), **(record or {})},
        stop_after=stop_after,
    )
    return model, result
