"""A toy regression the trainer's tests train: y = x @ W + noise, a small network, its loss and collate."""

from __future__ import annotations

from dataclasses import dataclass

import torch
from torch.utils.data import Dataset

from vkt_train import TrainConfig


@dataclass
class Pairs:
    x: torch.Tensor
    y: torch.Tensor

    def to(self, device):
        return Pairs(self.x.to(device), self.y.to(device))


class Regression(Dataset):
    """y = x @ W + noise for a fixed W: something a small network learns, deterministically indexed."""

    def __init__(self, n: int = 256, seed: int = 0):
        g = torch.Generator().manual_seed(seed)
        self.x = torch.randn(n, 8, generator=g)
        self.y = self.x @ torch.randn(8, 2, generator=g) + 0.01 * torch.randn(n, 2, generator=g)

    def __len__(self) -> int:
        return len(self.x)

    def __getitem__(self, i):
        return self.x[i], self.y[i]


def collate(items) -> Pairs:
    return Pairs(torch.stack([x for x, _ in items]), torch.stack([y for _, y in items]))


def mse(model, batch: Pairs):
    loss = torch.nn.functional.mse_loss(model(batch.x), batch.y)
    return loss, {}


def network(seed: int = 0) -> torch.nn.Module:
    torch.manual_seed(seed)
    return torch.nn.Sequential(torch.nn.Linear(8, 16), torch.nn.Dropout(0.1), torch.nn.Tanh(), torch.nn.Linear(16, 2))


CONFIG = TrainConfig(steps=30, batch_size=16, lr=1e-2, warmup_steps=5, checkpoint_every=10, log_every=5)
