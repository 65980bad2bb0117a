"""Action normalisation: the one convention every policy trains and deploys with.

Per environment and action dimension, z = (a - mean) / std, with the mean and standard deviation of that
environment's recorded actions (std floored at `MIN_STD`, so a dimension that never moves, such as a gripper
that stays open, stays finite). BCT's per-environment heads, the VKT conv head and the image-free reference all
fit it on their training actions, learn in z units (L1), and undo it at deployment with the same object, saved
beside the weights as `action_normalisation.json`. Without it ALOHA's joint radians, Meta-World's metres and the
binary grippers would weigh arbitrarily in one L1 loss.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import asdict, dataclass, replace
from pathlib import Path

import numpy as np
import torch

from vkt_core.records import read_record, write_record
from vkt_data.batch import Batch

NORMALISATION_FILE = "action_normalisation.json"
MIN_STD = 1e-3


def action_statistics(actions: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The mean and floored standard deviation of every dimension of actions (N, A)."""
    actions = np.asarray(actions, dtype=np.float64)
    if actions.ndim != 2 or len(actions) == 0:
        raise ValueError(f"action statistics need actions of shape (N, A) with N >= 1, got {actions.shape}")
    return actions.mean(0), np.maximum(actions.std(0), MIN_STD)


@dataclass(frozen=True)
class ActionNormalisation:
    """Per-environment mean and std of every action dimension, indexed by env_id."""

    mean: tuple[tuple[float, ...], ...]
    std: tuple[tuple[float, ...], ...]

    @classmethod
    def fit(cls, actions_per_env: Sequence[Sequence[np.ndarray]]) -> ActionNormalisation:
        """From each environment's episodes of actions (S, A), in env_id order."""
        means, stds = [], []
        for episodes in actions_per_env:
            mean, std = action_statistics(np.concatenate(list(episodes)))
            means.append(tuple(mean.tolist()))
            stds.append(tuple(std.tolist()))
        return cls(tuple(means), tuple(stds))

    @classmethod
    def of(cls, datasets) -> ActionNormalisation:
        """From datasets (ChainSamples) that carry env_id 0, 1, ...: their recorded actions."""
        ordered = sorted(datasets, key=lambda d: d.env_id)
        return cls.fit([d.actions_per_episode for d in ordered])

    def _tables(self, width: int, like: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """(environments, width) mean and std, padded with 0 and 1 (a batch may hold fewer dimensions)."""
        full = max(width, *(len(m) for m in self.mean))
        mean = torch.zeros(len(self.mean), full, dtype=like.dtype, device=like.device)
        std = torch.ones_like(mean)
        for env, (m, s) in enumerate(zip(self.mean, self.std, strict=True)):
            mean[env, : len(m)], std[env, : len(s)] = torch.tensor(m), torch.tensor(s)
        return mean[:, :width], std[:, :width]

    def normalise(self, batch: Batch) -> Batch:
        """The batch with its actions in z units of each sample's environment (padded dimensions 0)."""
        mean, std = self._tables(batch.actions.shape[-1], batch.actions)
        z = (batch.actions - mean[batch.env_id, None]) / std[batch.env_id, None]
        return replace(batch, actions=z * batch.action_mask[:, None])

    def normalise_actions(self, actions: torch.Tensor, env_id: int) -> torch.Tensor:
        """Actions (..., A) of environment `env_id` in its z units."""
        mean, std = self._tables(actions.shape[-1], actions)
        return (actions - mean[env_id]) / std[env_id]

    def denormalise(self, actions: torch.Tensor, env_id: int) -> torch.Tensor:
        """z units (..., A) of environment `env_id` back to its action units."""
        mean, std = self._tables(actions.shape[-1], actions)
        return actions * std[env_id] + mean[env_id]

    def save(self, folder: Path) -> None:
        write_record(Path(folder) / NORMALISATION_FILE, asdict(self), indent=None)

    @classmethod
    def load(cls, folder: Path) -> ActionNormalisation:
        path = Path(folder) / NORMALISATION_FILE
        if not path.is_file():
            raise FileNotFoundError(f"{path} not found: the run was trained without an action normalisation")
        values = read_record(path)
        return cls(tuple(map(tuple, values["mean"])), tuple(map(tuple, values["std"])))
