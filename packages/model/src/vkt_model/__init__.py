"""vkt_model: the Visual Kinematics Transformer (VKT), its BCT and single-view variants, and the point-set losses.

    from vkt_model import VisualKinematicsTransformer, preset, training_loss
    config = preset("default")                       # or "smoke", or "paper" (CLIP ViT-B/16, LoRA, L=8, T=20, N=100)
    model = VisualKinematicsTransformer(config)
    out = model(batch.images, batch.view_mask, batch.text_mask, text_tokens=batch.text_tokens)
    out.chains              # (B, V, T, N, 2) in [-1, 1]: the current chain and T-1 future ones, per view
    out.kinematics_tokens   # (B, V, T, D): what the action heads (vkt_heads) read
    loss, logs = training_loss(out, batch, config)   # EMD by config.loss.backend; BCT: L1 on actions

geomloss, POT, numba (the exact solver) and safetensors are imported only when a backend is used or a checkpoint read;
the CLIP towers are vkt_model.clip's own, so building a model imports no model library.
"""

from vkt_model.action_head import ConvActionHead
from vkt_model.config import LossConfig, TextConfig, VisionConfig, VKTConfig, preset
from vkt_model.consistency import epipolar_consistency, fundamental_matrix
from vkt_model.encoders import TextEncoder, VisionEncoder
from vkt_model.losses import (
    ChainLoss,
    action_loss,
    chain_loss,
    chamfer,
    emd_exact,
    emd_pot,
    emd_sinkhorn,
    point_set_distance,
    resample_targets,
)
from vkt_model.objective import training_loss
from vkt_model.vkt import Attention, DualAttentionBlock, VisualKinematicsTransformer, VKTOutput

__all__ = [
    "Attention",
    "ChainLoss",
    "ConvActionHead",
    "DualAttentionBlock",
    "LossConfig",
    "TextConfig",
    "TextEncoder",
    "VKTConfig",
    "VKTOutput",
    "VisionConfig",
    "VisionEncoder",
    "VisualKinematicsTransformer",
    "action_loss",
    "chain_loss",
    "chamfer",
    "emd_exact",
    "emd_pot",
    "emd_sinkhorn",
    "epipolar_consistency",
    "fundamental_matrix",
    "point_set_distance",
    "preset",
    "resample_targets",
    "training_loss",
]
