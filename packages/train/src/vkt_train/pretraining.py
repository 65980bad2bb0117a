"""What is pretrained: VKT on chains only (EMD), BCT on actions only (per-environment heads), general or
specialized by the datasets it is given.

General pretraining mixes every environment in each batch; specialized pretraining sees one. VKT never sees an
action. BCT needs what the paper calls the manual engineering that VKT avoids; here that is exactly:
  1. one conv head per environment (its own action size), chosen by the sample's environment id;
  2. per-environment, per-dimension action normalisation (`vkt_data.ActionNormalisation`, the one every policy
     uses), saved beside the run and undone at deployment.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import asdict
from pathlib import Path

import torch

from vkt_data import ActionNormalisation, Batch, ChainSamples, collate
from vkt_model import VisualKinematicsTransformer, VKTConfig, training_loss
from vkt_train.config import TrainConfig
from vkt_train.trainer import TrainResult, train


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
    fresh: bool = False,
    device: str = "auto",
    validate=None,
) -> tuple[VisualKinematicsTransformer, TrainResult]:
    """Build the network from `config` (seeded by the train config), train it on `device`, return it with the
    result. `fresh=True` starts again in a run folder that has checkpoints; `validate`, its held-out errors at each
    checkpoint (see vkt_train.train)."""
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
        normalisation = ActionNormalisation.of(datasets)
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
        fresh=fresh,
        device=device,
        validate=validate,
    )
    if normalisation is not None:  # after training: a refused resume leaves the run's own normalisation in place
        normalisation.save(run)
    return model, result
