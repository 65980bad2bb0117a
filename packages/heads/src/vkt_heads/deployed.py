"""Backbone plus head: the frozen VKT backbone (point branch dropped) and a head from kinematics tokens to actions.

The paper (Fig. A1): freeze the trained VKT, drop the point-set branch, and apply a 1D convolution over the T
kinematics tokens to get the actions of the next T steps. The head reads each view's tokens; with several views
the per-view actions are averaged (as single-view VKT does at deployment, and as BCT's heads do). The head
speaks in the environment's z-normalised action units (`vkt_data.ActionNormalisation`, fitted on the head's
training actions, as BCT's and the image-free reference's are); `DeployedVKT` undoes that, so it returns
actions in the environment's own units. A frozen backbone is the pretraining checkpoint's, unchanged, so a head's
checkpoint leaves it out (`DeployedVKT.frozen_base`): it holds the head alone and a fingerprint of its backbone.
"""

from __future__ import annotations

import torch
from torch import nn

from vkt_data import ActionNormalisation
from vkt_model import ConvActionHead, VisualKinematicsTransformer, VKTOutput
from vkt_model.config import PAPER_HEAD_HIDDEN


def paper_head(dim: int, action_dim: int, horizon: int) -> ConvActionHead:
    """The deployment head: conv (D -> 62, kernel 3) then conv (62 -> A, kernel 3) along T (PAPER_HEAD_HIDDEN:
    BCT's heads are its size). At the paper's D=512 with 8-d actions that is 96.8K parameters, the paper's
    "about 96K (<0.1%)"."""
    del horizon  # the convolutions keep the T axis: any horizon works
    return ConvActionHead(dim, action_dim, hidden=PAPER_HEAD_HIDDEN, kernel=3)


class DeployedVKT(nn.Module):
    """`backbone` frozen (no gradients, eval mode, whatever `train()` says), `head` trained, `normalisation` the
    one environment's action normalisation (env_id 0). With `freeze=False` the backbone trains too, its trainable
    parameters as in pretraining: the paper's full fine-tuning on Open-X."""

    def __init__(
        self,
        backbone: VisualKinematicsTransformer,
        head: nn.Module,
        normalisation: ActionNormalisation,
        freeze: bool = True,
    ):
        super().__init__()
        if len(normalisation.mean) != 1:
            raise ValueError(
                f"DeployedVKT acts in one environment: its normalisation must have one, got {len(normalisation.mean)}"
            )
        self.backbone, self.head, self.freeze = backbone, head, freeze
        self.normalisation = normalisation
        if freeze:
            for parameter in backbone.parameters():
                parameter.requires_grad_(False)
            backbone.eval()

    def frozen_base(self) -> tuple[str, list[str]] | None:
        """With `freeze`, every backbone tensor is the backbone checkpoint's: checkpoints store the head alone."""
        if not self.freeze:
            return None
        return "the backbone checkpoint", [f"backbone.{key}" for key in self.backbone.state_dict()]

    def train(self, mode: bool = True) -> DeployedVKT:
        super().train(mode)
        if self.freeze:
            self.backbone.eval()  # dropout and the like stay off in the frozen backbone
        return self

    def forward(self, images, view_mask, text_mask, text_tokens) -> tuple[torch.Tensor, VKTOutput]:
        """Actions (B, T, A) in the environment's units and the backbone's output (its chains, for overlays)."""
        with torch.set_grad_enabled(torch.is_grad_enabled() and not self.freeze):
            out = self.backbone(images, view_mask, text_mask, text_tokens=text_tokens)
        B, V, T = out.kinematics_tokens.shape[:3]
        per_view = self.head(out.kinematics_tokens.flatten(0, 1)).view(B, V, T, -1)  # (B, V, T, A)
        weights = view_mask.to(per_view.dtype) / view_mask.sum(-1, keepdim=True)  # (B, V)
        return self.normalisation.denormalise((per_view * weights[:, :, None, None]).sum(1), 0), out


class DeployedBCT(nn.Module):
    """BCT at deployment: the network's own head for one environment, its actions de-normalised."""

    def __init__(self, backbone: VisualKinematicsTransformer, env_id: int, normalisation: ActionNormalisation):
        super().__init__()
        if backbone.config.variant != "bct":
            raise ValueError(f"DeployedBCT needs a BCT network, got variant {backbone.config.variant!r}")
        self.backbone, self.env_id, self.normalisation = backbone.eval(), env_id, normalisation
        self.action_dim = backbone.config.action_dims[env_id]

    def forward(self, images, view_mask, text_mask, text_tokens) -> tuple[torch.Tensor, VKTOutput]:
        env = torch.full((images.shape[0],), self.env_id, dtype=torch.int64, device=images.device)
        with torch.no_grad():
            out = self.backbone(images, view_mask, text_mask, text_tokens=text_tokens, env_id=env)
        return self.normalisation.denormalise(out.actions[..., : self.action_dim], self.env_id), out
