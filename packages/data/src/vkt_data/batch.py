"""The training batch every model consumes: views, instruction, T future chains per view, T actions.

Environments differ in their number of views and their action size, so a batch pads both and carries masks:
a model must ignore padded views (`view_mask`) and padded action dimensions (`action_mask`), never fail on them.
Shapes use B batch, V views (the most in the batch), T horizon, M chain points per view, L text tokens,
A action size (the largest in the batch).
"""

from __future__ import annotations

from dataclasses import dataclass, fields, replace

import torch


@dataclass(frozen=True)
class Batch:
    images: torch.Tensor  # (B, V, 3, H, W) float32 in [0, 1]; padded views are zeros
    view_mask: torch.Tensor  # (B, V) bool, True for a real view
    text_tokens: torch.Tensor  # (B, L) int64 token ids, padded with 0
    text_mask: torch.Tensor  # (B, L) bool, True for a real token (EOT included)
    chains: torch.Tensor  # (B, V, T, M, 2) float32, chain points normalised to [-1, 1] (x right, y down)
    chain_visible: torch.Tensor  # (B, V, T, M) bool, False for points behind the camera, outside or padded
    actions: torch.Tensor  # (B, T, A) float32 in each environment's own action space, zero-padded
    action_mask: torch.Tensor  # (B, A) bool, True for the dimensions the sample's environment has
    env_id: torch.Tensor  # (B,) int64, index into the dataset mixture's environments
    task_id: torch.Tensor  # (B,) int64, index into the environment's tasks
    intrinsics: torch.Tensor | None = None  # (B, V, 3, 3) at the image's current size, when known
    world_to_camera: torch.Tensor | None = None  # (B, V, 4, 4) OpenCV axes, when known

    def __post_init__(self) -> None:
        B, V = self.view_mask.shape
        expected = {
            "images": (B, V, 3),
            "text_tokens": (B,),
            "text_mask": tuple(self.text_tokens.shape),
            "chains": (B, V),
            "chain_visible": tuple(self.chains.shape[:4]),
            "actions": (B,),
            "action_mask": (B, self.actions.shape[-1]),
            "env_id": (B,),
            "task_id": (B,),
        }
        for name, prefix in expected.items():
            shape = tuple(getattr(self, name).shape)
            if shape[: len(prefix)] != prefix:
                raise ValueError(f"Batch.{name} has shape {shape}; expected it to start with {prefix}")
        if self.chains.shape[-1] != 2 or self.chains.ndim != 5:
            raise ValueError(f"Batch.chains must be (B, V, T, M, 2), got {tuple(self.chains.shape)}")
        if self.actions.ndim != 3 or self.actions.shape[1] != self.chains.shape[2]:
            raise ValueError(
                f"Batch.actions must be (B, T, A) with T = {self.chains.shape[2]}, got {tuple(self.actions.shape)}"
            )

    @property
    def size(self) -> int:
        return self.view_mask.shape[0]

    @property
    def horizon(self) -> int:
        return self.chains.shape[2]

    def to(self, device: torch.device | str) -> Batch:
        moved = {f.name: getattr(self, f.name).to(device) for f in fields(self) if getattr(self, f.name) is not None}
        return replace(self, **moved)
