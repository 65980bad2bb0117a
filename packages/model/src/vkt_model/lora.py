"""LoRA (Hu et al., 2021): a frozen linear layer plus a trained low-rank update, y = W x + b + (alpha / r) B A x.

`add_lora` turns the linear layers of a module whose names end in one of `targets` into `LoRALinear`s that keep
their weight and bias (the same parameters, under the same state-dict keys) and add `lora_A` (r x in, Kaiming-
uniform as nn.Linear's own weights) and `lora_B` (out x r, zero), so an adapted layer starts as the base layer.
"""

from __future__ import annotations

import math

import torch
import torch.nn.functional as F
from torch import nn


class LoRALinear(nn.Linear):
    def __init__(self, base: nn.Linear, rank: int, alpha: float, dropout: float = 0.0):
        nn.Module.__init__(self)
        self.in_features, self.out_features = base.in_features, base.out_features
        self.weight, self.bias = base.weight, base.bias
        self.scale = alpha / rank
        self.dropout = nn.Dropout(dropout) if dropout else nn.Identity()
        factory = {"device": base.weight.device, "dtype": base.weight.dtype}
        self.lora_A = nn.Parameter(torch.empty(rank, base.in_features, **factory))
        self.lora_B = nn.Parameter(torch.zeros(base.out_features, rank, **factory))
        nn.init.kaiming_uniform_(self.lora_A, a=math.sqrt(5))

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        update = F.linear(F.linear(self.dropout(x), self.lora_A), self.lora_B)
        return F.linear(x, self.weight, self.bias) + self.scale * update

    def extra_repr(self) -> str:
        return f"{super().extra_repr()}, rank={self.lora_A.shape[0]}, scale={self.scale:g}"


def add_lora(module: nn.Module, targets: tuple[str, ...], rank: int, alpha: float, dropout: float = 0.0) -> list[str]:
    """Adapt every nn.Linear of `module` whose name's last part is in `targets`; returns the adapted names. A
    target that names no linear layer is an error, naming it."""
    adapted = []
    for name, child in list(module.named_modules()):
        if name.rsplit(".", 1)[-1] in targets and isinstance(child, nn.Linear) and not isinstance(child, LoRALinear):
            parent, _, attribute = name.rpartition(".")
            setattr(module.get_submodule(parent), attribute, LoRALinear(child, rank, alpha, dropout))
            adapted.append(name)
    missing = [t for t in targets if not any(name.rsplit(".", 1)[-1] == t for name in adapted)]
    if missing:
        raise ValueError(f"{missing} match none of the linear layers")
    return adapted
