"""The training loop shared by VKT pretraining, BCT and head fitting.

AdamW with linear warmup and cosine decay, optional gradient clipping and accumulation, bf16 autocast on GPUs,
data parallel through torchrun/DDP, checkpoints every K steps and at the end, and resume: a restarted run
continues from its last checkpoint by itself (weights, optimizer, scheduler, RNG states and the position in the
data stream), so on the CPU a killed and resumed run ends with the same weights as an uninterrupted one.

Resuming never mixes two runs: a checkpoint made with another config (the record: the TrainConfig and whatever
the caller adds, such as the model config) is refused with a ResumeMismatch naming every field that differs,
unless `fresh=True` asks to delete the run's checkpoints and metrics and start again; only the fields in
config.RESUMABLE_CHANGES may change. The record holds the device's type ("cpu" or "cuda"; not its index, so a
rank may resume on another GPU): a CUDA run's numbers are not the CPU's, so a run resumes on the kind of device
it was made on only, and exactly so on the CPU. A run resumes from the newest intact, finite checkpoint (see
checkpoint.resume_point), after removing what killed writes left behind; a run whose weights turn non-finite
stops without writing them (NonFiniteWeights), as one whose loss does (NonFiniteLoss).
"""

from __future__ import annotations

import contextlib
import json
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
from vkt_train.checkpoint import (
    Checkpoint,
    discard_checkpoints,
    latest_checkpoint,
    non_finite,
    prune_checkpoints,
    read_checkpoint,
    remove_leftovers,
    restore,
    resume_point,
    save_checkpoint,
)
from vkt_train.config import RESUMABLE_CHANGES, TrainConfig
from vkt_train.distributed import Context, barrier, init_distributed
from vkt_train.metrics import MetricsLog, discard_metrics, remove_temporary_files

log = logging.getLogger(__name__)
LossFn = Callable[[torch.nn.Module, object], tuple[torch.Tensor, dict[str, torch.Tensor]]]


class NonFiniteLoss(FloatingPointError):
    pass


class NonFiniteWeights(FloatingPointError):
    """The weights or optimizer state became NaN or infinite (with a finite loss); nothing was written."""


class ResumeMismatch(ValueError):
    """The run folder's checkpoint was made with another config than the one the run is started with."""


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
    fresh: bool = False,
    device: str = "auto",
    validate: Callable[[torch.nn.Module], dict[str, float | None]] | None = None,
) -> TrainResult:
    """Train the parameters of `model` that require gradients on `device` (vkt_train.distributed.DEVICES:
    "cuda" stops with NoCudaDevice where there is none); `record` (the run's config) goes into every
    checkpoint, with the device's type. `stop_after` ends the loop early at that step, as a kill would (for
    tests and time limits). A run folder with checkpoints resumes from the newest intact one if it was made with
    the same config (a ResumeMismatch otherwise); `fresh=True` deletes its checkpoints and metrics first and
    starts at step 0. `validate(model)`, where given, is called at every checkpoint on the main rank, the model
    in eval mode and torch's RNG forked (the run's draws are those of a run without it); its values (held-out
    errors) join that step's metrics row."""
    run = Path(run)
    context = init_distributed(device)
    model.to(context.device)
    parameters = [p for p in model.parameters() if p.requires_grad]
    if not parameters:
        raise ValueError("train: the model has no parameter that requires gradients")
    optimizer = torch.optim.AdamW(parameters, lr=config.lr, weight_decay=config.weight_decay)
    scheduler = torch.optim.lr_scheduler.LambdaLR(optimizer, warmup_cosine(config))
    record = {"train": asdict(config), "device": context.device.type, **(record or {})}
    start, checkpoint = 0, None
    if (resumed := _resume_point(run, context, fresh)) is not None:
        _check_unchanged(run, resumed, record)
        start, checkpoint = restore(resumed, model, optimizer, scheduler), resumed.path
        log.info("resuming %s from step %d", run, start)
        del resumed  # the weights are in the model now
    else:  # a fresh run's draws (the samples', dropout's) follow its seed, not what ran before it in the process
        torch.manual_seed(config.seed)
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
        saving = done % config.checkpoint_every == 0 or done == config.steps or done in config.keep_steps
        held_out = _validated(model, validate) if saving and context.main and validate is not None else {}
        if context.main and (done % config.log_every == 0 or done == config.steps):
            means = {name: _measured_mean(values) for name, values in window.items()}
            metrics.log(
                {"step": done, "lr": scheduler.get_last_lr()[0], "samples_per_second": rate, **means, **held_out}
            )
            window.clear()
        elif held_out:
            metrics.log({"step": done, **held_out})
        progress.set_postfix(loss=f"{loss_value:.4f}", samples_s=f"{rate:.0f}")
        progress.update()
        if saving:
            checkpoint = _checkpoint(run, done, model, optimizer, scheduler, record, config, context)
        if stop_after is not None and done >= stop_after:
            break
    progress.close()
    metrics.close()
    return TrainResult(step + 1, latest_checkpoint(run), loss_value, rate)


def _measured_mean(values: list[float]) -> float | None:
    """The mean over a logging window of the steps that measured a term: a chain step that no target of a batch
    showed logs NaN (vkt_model.losses), left out here; None (null in metrics.json) where no step measured it."""
    measured = [v for v in values if not math.isnan(v)]
    return sum(measured) / len(measured) if measured else None


def _validated(
    model: torch.nn.Module, validate: Callable[[torch.nn.Module], dict[str, float | None]]
) -> dict[str, float | None]:
    """validate(model) in eval mode, under a fork of torch's RNG (CPU and the model's GPU): training goes on with
    the draws it would have made without it. A held-out error it could not measure is None."""
    device = next(model.parameters()).device
    with torch.random.fork_rng(devices=[device] if device.type == "cuda" else []), torch.no_grad():
        model.eval()
        try:
            return {name: None if value is None else float(value) for name, value in validate(model).items()}
        finally:
            model.train()


def _resume_point(run: Path, context: Context, fresh: bool) -> Checkpoint | None:
    """The checkpoint the run continues from, read, on every rank; the main rank alone changes the folder."""
    found = None
    if context.main:
        if fresh:
            discard_checkpoints(run)
            discard_metrics(run)
            log.info("%s: starting fresh (fresh=True): its checkpoints and metrics are deleted", run)
        remove_leftovers(run)
        remove_temporary_files(run)
        found = resume_point(run)  # moves unusable checkpoints aside, so the others find the same one
    barrier(context)
    if not context.main and (path := latest_checkpoint(run)) is not None:
        found = read_checkpoint(path)
    return found


_ABSENT = object()


def _comparable(record: dict) -> dict[str, object]:
    """The record as flat `name: value` pairs: TrainConfig fields by their names (less those a resume may
    change), the rest by dotted paths (`model.dim`, `model.loss.backend`), values as JSON gives them back."""
    flat: dict[str, object] = {}

    def walk(name: str, value: object) -> None:
        if isinstance(value, dict) and value:
            for key, inner in value.items():
                walk(f"{name}.{key}", inner)
        else:
            flat[name] = value

    for key, value in json.loads(json.dumps(record)).items():
        if key == "train" and isinstance(value, dict):
            flat |= {name: v for name, v in value.items() if name not in RESUMABLE_CHANGES}
        else:
            walk(key, value)
    return flat


def _check_unchanged(run: Path, checkpoint: Checkpoint, record: dict) -> None:
    old, new = _comparable(checkpoint.config), _comparable(record)
    changed = [name for name in {**old, **new} if old.get(name, _ABSENT) != new.get(name, _ABSENT)]
    if not changed:
        return

    def values(flat: dict) -> str:
        shown = ("(absent)" if flat.get(n, _ABSENT) is _ABSENT else json.dumps(flat[n]) for n in changed)
        return ", ".join(f"{name}={value}" for name, value in zip(changed, shown, strict=True))

    raise ResumeMismatch(
        f"{run}: cannot resume: the checkpoint at step {checkpoint.step} was trained with {values(old)}; "
        f"the config now says {values(new)}. Put the old values back to resume, or delete the folder or pass "
        "fresh=True to start again"
    )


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
    # on every rank (the same weights under DDP), so that all stop together rather than wait for the main one
    if bad := non_finite(model.state_dict()) + non_finite(optimizer.state_dict()["state"], "optimizer"):
        last = latest_checkpoint(run)
        raise NonFiniteWeights(
            f"{run}: the weights became non-finite by step {step} although the loss was finite "
            f"({', '.join(bad[:3])}{' and more' if len(bad) > 3 else ''}); the run stops without writing them, "
            f"so a rerun resumes from {last or 'step 0'}. Look at the learning rate, the gradient clipping and "
            "the inputs."
        )
    path = None
    if context.main:
        path = save_checkpoint(run, step, model, optimizer, scheduler, record)
        prune_checkpoints(run, keep_last=2, keep_steps=config.keep_steps)
    barrier(context)
    return path
