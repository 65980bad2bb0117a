"""Head fitting: train a head on the frozen backbone's kinematics tokens with behaviour cloning (L1 on the
environment's z-normalised actions, the model's own `ActionNormalisation`, as BCT trains).

`data_fraction` keeps the first fraction of each dataset's episodes (at least one), for the paper's figure of
average length against head training data (1%, 5%, ...). The trainer logs the head's behaviour-cloning loss
every `log_every` steps to the run's `metrics.json` (the paper's Fig. A2 curves).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import replace
from pathlib import Path

import numpy as np
import torch
from torch.utils.data import DataLoader, Dataset, Subset

from vkt_data import Batch, ChainSamples, collate
from vkt_heads.deployed import DeployedVKT
from vkt_model import action_loss
from vkt_train import TrainConfig, TrainResult, train


def head_loss(model: DeployedVKT, batch: Batch):
    """L1 in the environment's z units: the predicted and the demonstrated actions normalised alike."""
    actions, _ = model(batch.images, batch.view_mask, batch.text_mask, batch.text_tokens)
    normalisation = getattr(model, "module", model).normalisation  # unwrapped from DistributedDataParallel
    width = actions.shape[-1]
    batch = replace(batch, actions=batch.actions[..., :width], action_mask=batch.action_mask[:, :width])
    batch = normalisation.normalise(replace(batch, env_id=torch.zeros_like(batch.env_id)))
    loss = action_loss(normalisation.normalise_actions(actions, 0), batch.actions, batch.action_mask)
    return loss, {"head_l1": loss.detach()}


@torch.no_grad()
def validation_l1(model: DeployedVKT, dataset: Dataset, batch_size: int = 32) -> np.ndarray:
    """Each validation sample's action L1 (mean over its T steps and action dimensions), in eval mode, on the
    model's device."""
    was_training = model.training
    model.eval()
    device = next(model.parameters()).device
    errors = []
    for batch in DataLoader(dataset, batch_size=batch_size, collate_fn=collate):
        batch = batch.to(device)
        actions, _ = model(batch.images, batch.view_mask, batch.text_mask, batch.text_tokens)
        width = actions.shape[-1]
        mask = batch.action_mask[:, None, :width].to(actions.dtype)
        error = ((actions - batch.actions[..., :width]).abs() * mask).sum((1, 2))
        errors.append(error / (mask.sum((1, 2)) * actions.shape[1]))
    model.train(was_training)
    return torch.cat(errors).cpu().numpy()


def episode_fraction(samples: ChainSamples, fraction: float) -> Subset:
    """The samples of the first ceil(fraction x episodes) episodes (at least one)."""
    if not 0 < fraction <= 1:
        raise ValueError(f"data_fraction must lie in (0, 1], got {fraction}")
    episodes = max(1, math.ceil(fraction * len(samples.store)))
    keep = np.flatnonzero(samples.index[:, 0] < episodes)
    return Subset(samples, keep.tolist())


def fit_head(
    model: DeployedVKT,
    datasets: Sequence[ChainSamples],
    config: TrainConfig,
    run: str | Path,
    data_fraction: float = 1.0,
    record: dict | None = None,
    fresh: bool = False,
    device: str = "auto",
    validate=None,
) -> TrainResult:
    """Train `model`'s head on the datasets' samples on `device` (vkt_train.train; `validate`: its held-out
    errors at each checkpoint); its action normalisation is
    saved beside the checkpoints once training is done (so a resume the trainer refuses, ResumeMismatch, leaves
    the run's own in place). A run folder with checkpoints resumes from them; `fresh=True` deletes them first
    (see vkt_train.train)."""
    subsets = [episode_fraction(d, data_fraction) for d in datasets]
    weights = [len(s) for s in subsets]  # one environment at a time in the paper; several mix by size
    result = train(
        model,
        head_loss,
        subsets,
        weights,
        config,
        run,
        collate,
        record={"data_fraction": data_fraction, **(record or {})},
        fresh=fresh,
        device=device,
        validate=validate,
    )
    model.normalisation.save(Path(run))
    return result
