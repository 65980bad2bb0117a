"""The trainer's configuration: every number that changes a run, validated with errors that name the field."""

from __future__ import annotations

from dataclasses import dataclass

WANDB_MODES = ("disabled", "offline", "online")

# The fields a resumed run may change: they decide what is logged, which checkpoints are written and kept and
# how many processes load the data, never an update, a draw or the schedule (a sample's random draws follow its
# position in the stream, vkt_data.mixing, not the process that loads it). Every other field refuses a resume:
# steps sets the cosine schedule and the data stream, bf16 changes the numbers. The device is no field (train's
# `device` argument sets it), but its type is in the record and refuses a resume as these do: a checkpoint made
# on the CPU continues on the CPU only, one made on a GPU on a GPU.
RESUMABLE_CHANGES = ("checkpoint_every", "keep_steps", "log_every", "wandb", "workers")


@dataclass(frozen=True)
class TrainConfig:
    steps: int = 1000
    batch_size: int = 32  # per optimizer step, over all ranks and accumulation steps together
    lr: float = 3e-4  # the authors' release: AdamW 3e-4, weight decay 1e-3
    weight_decay: float = 1e-3
    warmup_steps: int = 100  # linear warmup (the release: 1000), then cosine decay to min_lr
    min_lr: float = 3e-6
    grad_clip: float | None = 1.0  # max gradient norm; None disables clipping
    accumulate: int = 1  # micro-batches per optimizer step
    checkpoint_every: int = 200  # steps between checkpoints (one is always written at the end)
    keep_steps: tuple[int, ...] = ()  # checkpoints kept for good, e.g. backbones at several pretraining steps
    seed: int = 0
    workers: int = 0  # DataLoader worker processes per rank
    bf16: bool = True  # autocast to bfloat16 on CUDA (ignored on the CPU)
    log_every: int = 10
    wandb: str = "disabled"  # "disabled", "offline" or "online"

    def __post_init__(self) -> None:
        for name in ("steps", "batch_size", "accumulate", "checkpoint_every", "log_every"):
            if not isinstance(getattr(self, name), int) or getattr(self, name) < 1:
                raise ValueError(f"TrainConfig.{name} must be a positive integer, got {getattr(self, name)!r}")
        if self.batch_size % self.accumulate:
            raise ValueError(
                f"TrainConfig.batch_size ({self.batch_size}) must be a multiple of accumulate ({self.accumulate})"
            )
        if not 0 < self.min_lr <= self.lr:
            raise ValueError(f"TrainConfig.min_lr must lie in (0, lr={self.lr}], got {self.min_lr}")
        if self.warmup_steps < 0 or self.workers < 0:
            raise ValueError("TrainConfig.warmup_steps and TrainConfig.workers must be non-negative")
        if self.grad_clip is not None and self.grad_clip <= 0:
            raise ValueError(f"TrainConfig.grad_clip must be positive or None, got {self.grad_clip}")
        if self.wandb not in WANDB_MODES:
            raise ValueError(f"TrainConfig.wandb must be one of {WANDB_MODES}, got {self.wandb!r}")
