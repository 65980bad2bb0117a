"""What each variant is trained on: VKT on chains (EMD, optionally + multi-view consistency), BCT on actions."""

from __future__ import annotations

import torch

from vkt_data.batch import Batch
from vkt_model.config import VKTConfig
from vkt_model.consistency import epipolar_consistency
from vkt_model.losses import action_loss, chain_loss
from vkt_model.vkt import VKTOutput


def training_loss(output: VKTOutput, batch: Batch, config: VKTConfig) -> tuple[torch.Tensor, dict[str, torch.Tensor]]:
    """The scalar to minimise and the detached terms to log (`chain_step_{t}` is the chain loss of step t)."""
    logs: dict[str, torch.Tensor] = {}
    if not config.predicts_chains:
        if output.actions is None:
            raise ValueError("the BCT variant's output has no actions")
        width = batch.actions.shape[-1]  # the widest environment in this batch; the heads pad to the widest overall
        loss = action_loss(output.actions[..., :width], batch.actions, batch.action_mask)
        logs["action_l1"] = loss.detach()
        return loss, logs
    if output.chains is None:
        raise ValueError(f"variant {config.variant!r} must predict chains")
    chains = chain_loss(output.chains, batch.chains, batch.chain_visible, config.loss)
    loss = chains.loss
    logs["chain"] = loss.detach()
    logs |= {f"chain_step_{t}": value for t, value in enumerate(chains.per_step)}
    weight = config.loss.consistency_weight
    if weight > 0 and batch.intrinsics is not None and batch.world_to_camera is not None:
        H, W = batch.images.shape[-2:]
        term = epipolar_consistency(output.chains, batch.view_mask, batch.intrinsics, batch.world_to_camera, W, H)
        logs["consistency"] = term.detach()
        loss = loss + weight * term
    return loss, logs
