"""A minimal 1D convolution head over the T kinematics tokens -> T actions.

Two convolutions along T (D -> hidden -> A). BCT trains one per environment inside the network; the paper's
deployment head on VKT's frozen backbone (Fig. A1; about 96K parameters, <0.1% of the network) is this head at
the width `vkt_heads.paper_head` gives it.
"""

from __future__ import annotations

import torch
from torch import nn


class ConvActionHead(nn.Module):
    """Kinematics tokens (N, T, D) -> actions (N, T, A): two 1D convolutions along the T axis, same length out."""

    def __init__(self, dim: int, action_dim: int, hidden: int = 64, kernel: int = 3):
        super().__init__()
        self.action_dim = action_dim
        self.conv1 = nn.Conv1d(dim, hidden, kernel, padding=kernel // 2)
        self.act = nn.GELU()
        self.conv2 = nn.Conv1d(hidden, action_dim, kernel, padding=kernel // 2)

    def forward(self, tokens: torch.Tensor) -> torch.Tensor:
        x = tokens.transpose(1, 2)  # (N, D, T)
        x = self.conv2(self.act(self.conv1(x)))  # (N, A, T)
        return x.transpose(1, 2)  # (N, T, A)
