"""The training loop shared by VKT pretraining, BCT and head fitting.

AdamW with linear warmup and cosine decay, optional gradient clipping and accumulation, bf16 autocast on GPUs,
data parallel through torchrun/DDP, checkpoints every K steps and at the end, and resume: a restarted run
continues from its last checkpoint by itself (weights, optimizer, scheduler, RNG states and the position in the
data stream), so on the CPU a killed and resumed run ends with the same weights as an uninterrupted one.
"""

from __future__ import annotations

import contextlib
import logging
import math
import time
from collections.abc import Callable, Sequence
from dataclasses import asdict, dataclass
from pathlib import Path

import torch
from torch.nn.parallel import DistributedDataParallel
from torch.utils.data import DataLoader, Dataset
from tqdm import tqdm

from vkt_data.mixing import mix
from vkt_train.checkpoint import latest_checkpoint, load_checkpoint, prune_checkpoints, save_checkpoint
from vkt_train.config import TrainConfig
from vkt_train.distributed import Context, barrier, init_distributed
from vkt_train.metrics import MetricsLog

log = logging.getLogger(__name__)
LossFn = Callable[[torch.nn.Module, object], tuple[torch.Tensor, dict[str, torch.Tensor]]]


class NonFiniteLoss(FloatingPointError):
    pass


@dataclass(frozen=True)
class TrainResult:
    steps: int
    checkpoint: Path
    final_loss: float
    samples_per_second: float


def warmup_cosine(config: TrainConfig) -> Callable[[int], float]:
    """The learning-rate factor of each step: linear from 0 to 1 over warmup, then cosine down to min_lr / lr."""
    floor = config.min_lr / config.lr

    def factor(step: int) -> float:
        if step < config.warmup_steps:
            return (step + 1) / config.warmup_steps
        progress = (step - config.warmup_steps) / max(1, config.steps - config.warmup_steps)
        return floor + (1 - floor) * 0.5 * (1 + math.cos(math.pi * min(progress, 1.0)))

    return factor


def _single_thread_worker(_: int) -> None:
    torch.set_num_threads(1)  # workers share the cores with the training process


def train(
    model: torch.nn.Module,
    loss_fn: LossFn,
    datasets: Sequence[Dataset],
    probabilities: Sequence[float],
    config: TrainConfig,
    run: str | Path,
    collate_fn: Callable,
    record: dict | None = None,
    stop_after: int | None = None,
) -> TrainResult:
    """Train the parameters of `model` that require gradients; `record` (the run's config) goes into every
    checkpoint. `stop_after` ends the loop early at that step, as a kill would (for tests and time limits)."""
    run = Path(run)
    context = init_distributed()
    model.to(context.device)
    parameters = [p for p in model.parameters() if p.requires_grad]
    if not parameters:
        raise ValueError("train: the model has no parameter that requires gradients")
    optimizer = torch.optim.AdamW(parameters, lr=config.lr, weight_decay=config.weight_decay)
    scheduler = torch.optim.lr_scheduler.LambdaLR(optimizer, warmup_cosine(config))
    record = {"train": asdict(config), **(record or {})}
    start = 0
    if (checkpoint := latest_checkpoint(run)) is not None:
        start = load_checkpoint(checkpoint, model, optimizer, scheduler)
        log.info("resuming %s from step %d", run, start)
    if start >= config.steps:
        return TrainResult(start, checkpoint, float("nan"), 0.0)
    network = DistributedDataParallel(model) if context.world_size > 1 else model
    loader = _loader(datasets, probabilities, config, context, collate_fn, start)
    metrics = MetricsLog(run, config.wandb if context.main else "disabled", record, resume_step=start)
    batches = iter(loader)
    progress = tqdm(total=config.steps, initial=start, desc=f"train {run.name}", unit="step", disable=not context.main)
    started, loss_value, step = time.perf_counter(), float("nan"), start
    window: dict[str, list[float]] = {}  # logged values since the last log row, averaged into it
    model.train()
    for step in range(start, config.steps):
        logs = _optimizer_step(network, loss_fn, batches, optimizer, config, context, step)
        scheduler.step()
        loss_value = float(logs["loss"])
        for name, value in logs.items():
            window.setdefault(name, []).append(value)
        done = step + 1
        rate = (done - start) * config.batch_size / (time.perf_counter() - started)
        if context.main and (done % config.log_every == 0 or done == config.steps):
            means = {name: sum(values) / len(values) for name, values in window.items()}
            metrics.log({"step": done, "lr": scheduler.get_last_lr()[0], "samples_per_second": rate, **means})
            window.clear()
        progress.set_postfix(loss=f"{loss_value:.4f}", samples_s=f"{rate:.0f}")
        progress.update()
        if done % config.checkpoint_every == 0 or done == config.steps or done in config.keep_steps:
            checkpoint = _checkpoint(run, done, model, optimizer, scheduler, record, config, context)
        if stop_after is not None and done >= stop_after:
            break
    progress.close()
    metrics.close()
    return TrainResult(step + 1, latest_checkpoint(run), loss_value, rate)


def _loader(datasets, probabilities, config: TrainConfig, context: Context, collate_fn, start: int) -> DataLoader:
    per_rank = config.batch_size // context.world_size
    if per_rank * context.world_size != config.batch_size or per_rank % config.accumulate:
        raise ValueError(
            f"TrainConfig.batch_size {config.batch_size} must split evenly over {context.world_size} ranks "
            f"and {config.accumulate} accumulation steps"
        )
    dataset, sampler = mix(
        datasets, probabilities, config.steps * config.batch_size, config.seed, rank=context.rank,
        world_size=context.world_size,
    )  # fmt: skip
    sampler.start = start * config.batch_size  # the draws the steps before the checkpoint consumed
    return DataLoader(
        dataset,
        batch_size=per_rank // config.accumulate,
        sampler=sampler,
        num_workers=config.workers,
        collate_fn=collate_fn,
        worker_init_fn=_single_thread_worker if config.workers else None,
        persistent_workers=config.workers > 0,
        generator=torch.Generator().manual_seed(config.seed),  # workers' seeds: never drawn from the global RNG
    )


def _optimizer_step(network, loss_fn: LossFn, batches, optimizer, config: TrainConfig, context: Context, step: int):
    autocast = (
        torch.autocast("cuda", dtype=torch.bfloat16)
        if config.bf16 and context.device.type == "cuda"
        else contextlib.nullcontext()
    )
    totals: dict[str, float] = {}
    for micro in range(config.accumulate):
        batch = next(batches).to(context.device)
        sync = micro == config.accumulate - 1 or not isinstance(network, DistributedDataParallel)
        with contextlib.nullcontext() if sync else network.no_sync(), autocast:
            loss, logs = loss_fn(network, batch)
            if not torch.isfinite(loss):
                raise NonFiniteLoss(
                    f"the training loss became {loss.item()} at step {step}; the run stops rather than write NaN "
                    "weights. Look at the learning rate and the inputs (images in [0, 1], chains in [-1, 1], masks)."
                )
            (loss / config.accumulate).backward()
        for name, value in {"loss": loss, **logs}.items():
            totals[name] = totals.get(name, 0.0) + float(value.detach()) / config.accumulate
    if config.grad_clip is not None:
        totals["grad_norm"] = float(torch.nn.utils.clip_grad_norm_(network.parameters(), config.grad_clip))
    optimizer.step()
    optimizer.zero_grad(set_to_none=True)
    return totals


def _checkpoint(run, step, model, optimizer, scheduler, record, config: TrainConfig, context: Context) -> Path:
    path = None
    if context.main:
        path = save_checkpoint(run, step, model, optimizer, scheduler, record)
        prune_checkpoints(run, keep_last=2, keep_steps=config.keep_steps)
    barrier(context)
    return path
