"""`vkt plan`: what a profile costs on a cluster, by arithmetic from its counts and the rates below.

The tasks are the sweep's (dvc.yaml expanded for the profile, as `vkt sweep` submits them); each stage kind's
work is its counts (steps, batch, views per sample, episodes, steps per episode, actions executed per
prediction) over a rate. Every rate is in RATES with its source; none is a GPU measurement of this project (no
GPU has been lent yet), so the GPU figures are the paper's hardware's, and the table is an estimate to size a
cluster file with, not a promise. A task whose wall time needs more legs than its time limit and max_retries
allow is flagged: it would fail after its last requeue.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from vkt_pipeline.cluster import ClusterProfile, dvc_stages, load_cluster
from vkt_pipeline.params import Params
from vkt_pipeline.profiles import load_params
from vkt_pipeline.resolved import resolved
from vkt_pipeline.sweep import expand_pipeline, params_file

# rate: (value, source). Views are camera images: a sample of Meta-World's holds 3, the others' 1.
RATES = {
    # the paper: 50,000 steps x 96 samples in about 22 h on two A6000s, its general mix averaging 5/3 views a
    # sample (RLBench 3, Calvin 1, ALOHA 1): 60.6 samples/s, 101 views/s, per GPU half of that
    "train_views_per_gpu_s": (50000 * 96 * (5 / 3) / (22 * 3600) / 2, "paper: 50k x 96 in ~22 h on 2 A6000s"),
    "head_step_share": (1 / 3, "assumed: a head step runs the frozen backbone forward only, 1/3 of a training step"),
    "inference_s_per_view": (0.02, "paper: 0.02 s per image on an NVIDIA 3060"),
    "cpu_forward_s_per_view": (1.6, "measured (docs/results.md): the paper-size network's CPU forward, 1.6 s a view"),
    "loader_samples_per_core_s": (43.0, "measured (docs/results.md): 43-47 samples/s a core, 224 px, 3 views, T=20"),
    "env_steps_per_core_s": (
        20.0,
        "measured (docs/results.md): Meta-World 20-30 steps/s, ALOHA 100-150, Calvin 76-129",
    ),
    "steps_per_episode": (300.0, "assumed: eval_max_steps, else Meta-World's limit of 300 (ALOHA's is 400)"),
    "checkpoint_gb": (
        (32.7e6 + 2 * 32.7e6) * 4 / 1e9,
        "measured (benchmarks/checkpoint_sizes.py): the 32.7M trained weights and AdamW's 2 x 32.7M, fp32; the "
        "frozen CLIP base is not stored",
    ),
    "head_checkpoint_gb": (3 * 96.8e3 * 4 / 1e9, "measured: the head's 96.8K weights and AdamW's 2 x 96.8K, fp32"),
}
KEEP_LAST = 1  # vkt_train keeps its newest checkpoint besides keep_steps


def rate(name: str) -> float:
    return RATES[name][0]


@dataclass(frozen=True)
class Work:
    """One task's estimate: GPU-hours, CPU core-hours, and its checkpoints' GB."""

    gpu_h: float = 0.0
    cpu_h: float = 0.0
    disk_gb: float = 0.0


def _views(params: Params, env: str) -> int:
    options = params.environments[env].options if env in params.environments else {}
    return len(options.get("cameras", [None]))


def _training(params: Params, envs: tuple[str, ...], steps: int, batch: int, share: float = 1.0) -> Work:
    weights = [params.mix_weights.get(env, 1.0) for env in envs]
    views = sum(w * _views(params, e) for w, e in zip(weights, envs, strict=True)) / sum(weights)
    samples = steps * batch
    return Work(
        gpu_h=samples * views * share / rate("train_views_per_gpu_s") / 3600,
        cpu_h=samples * views / 3 / rate("loader_samples_per_core_s") / 3600,
    )


def task_work(params: Params, stage: str, key: str | None, gpus: int = 1) -> Work:
    """The estimate of one task of `stage` (its foreach key) with `gpus` GPUs (evaluate without one runs the
    network on its CPU cores); zero for the stages not estimated (CPU minutes)."""
    if stage == "pretrain":
        run, train = params.runs[key], params.pretrain_train
        work = _training(params, run.envs, run.steps or train.steps, train.batch_size)
        kept = KEEP_LAST + len(train.keep_steps)
        return Work(work.gpu_h, work.cpu_h, kept * rate("checkpoint_gb"))
    if stage == "fit_head":
        policy = params.policies[key]
        if params.runs[policy.backbone].variant == "bct":
            return Work()  # BCT's heads trained with it
        head = params.head_train
        work = _training(params, (policy.env,), head.steps, head.batch_size, rate("head_step_share"))
        return Work(work.gpu_h, work.cpu_h, (KEEP_LAST + len(head.keep_steps)) * rate("head_checkpoint_gb"))
    if stage == "evaluate":
        policy = params.policies[key]
        settings = params.environments[policy.env]
        episodes = params.eval_repeats(key) * settings.eval_episodes * max(1, len(settings.tasks or ()))
        steps = episodes * len(params.replicates(key)) * (settings.eval_max_steps or rate("steps_per_episode"))
        views = steps / (params.execution.execute or 1) * _views(params, policy.env)  # the network's inputs
        environment = steps / rate("env_steps_per_core_s") / 3600
        if gpus == 0:
            return Work(cpu_h=environment + views * rate("cpu_forward_s_per_view") / 3600)
        return Work(gpu_h=views * rate("inference_s_per_view") / 3600, cpu_h=environment)
    if stage in ("openx_pretrain", "openx_finetune"):  # one view a video; fine-tuning: VKT's and BCT's
        train = params.openx.pretrain if stage == "openx_pretrain" else params.openx.finetune
        envs = tuple(params.openx.datasets) if stage == "openx_pretrain" else (key,)
        work = _training(params, envs, train.steps, train.batch_size)
        fits = 1 if stage == "openx_pretrain" else 2
        return Work(
            fits * work.gpu_h, fits * work.cpu_h, fits * (KEEP_LAST + len(train.keep_steps)) * rate("checkpoint_gb")
        )
    return Work()


ESTIMATED = ("pretrain", "fit_head", "evaluate", "openx_pretrain", "openx_finetune")  # the others: CPU minutes


@dataclass(frozen=True)
class Row:
    stage: str
    tasks: int
    gpus: int
    work: Work  # all its tasks
    longest_h: float  # the longest task's wall time
    timeout_h: float
    legs: int  # time limits the longest task needs
    allowed: int  # 1 + max_retries


def plan_rows(params: Params, definitions: dict, cluster: ClusterProfile) -> list[Row]:
    rows = []
    for stage in expand_pipeline(definitions, resolved(params)):  # as DVC reads params.yaml: replicates spelt out
        asked = [cluster.resources(stage.name, key) for key in stage.keys]  # <stage>@<pattern> entries too
        works = [task_work(params, stage.name, key, r.gpus) for key, r in zip(stage.keys, asked, strict=True)]
        walls = [max(w.gpu_h / max(r.gpus, 1), w.cpu_h / r.cpus) for w, r in zip(works, asked, strict=True)]
        longest = max(range(len(walls)), key=walls.__getitem__)
        total = Work(*(sum(getattr(w, f) for w in works) for f in ("gpu_h", "cpu_h", "disk_gb")))
        timeout = asked[longest].timeout_min / 60
        legs = max(1, math.ceil(walls[longest] / timeout))
        gpus = max(r.gpus for r in asked)
        rows.append(Row(stage.name, len(works), gpus, total, walls[longest], timeout, legs, 1 + cluster.max_retries))
    return rows


def render(rows: list[Row], gpus: int) -> str:
    """The table, then the wall time of every GPU stage on `gpus` GPUs, one stage after another."""
    lines = [
        "| stage | tasks | GPUs a task | GPU-h | CPU core-h | longest task h | time limit h | legs / allowed "
        "| disk GB |",
        "| --- | ---: | ---: | ---: | ---: | ---: | ---: | --- | ---: |",
    ]
    wall = 0.0
    for r in rows:
        flag = f"{r.legs} / {r.allowed}" + (" TOO SHORT" if r.legs > r.allowed else "")
        if r.stage not in ESTIMATED:
            lines.append(f"| {r.stage} | {r.tasks} | {r.gpus} | - | - | - | {r.timeout_h:.1f} | - | - |")
            continue
        lines.append(
            f"| {r.stage} | {r.tasks} | {r.gpus} | {r.work.gpu_h:.1f} | {r.work.cpu_h:.1f} | {r.longest_h:.1f} "
            f"| {r.timeout_h:.1f} | {flag} | {r.work.disk_gb:.0f} |"
        )
        if r.gpus:  # a stage's tasks share the GPUs; none is shorter than its longest task
            wall += max(r.work.gpu_h / gpus, r.longest_h)
    gpu_h = sum(r.work.gpu_h for r in rows)
    disk = sum(r.work.disk_gb for r in rows)
    lines += [
        "",
        f"GPU-h in all: {gpu_h:.0f}; on {gpus} GPUs, stage after stage: {wall:.0f} h; checkpoints: {disk:.0f} GB",
        "",
        "Rates (vkt_pipeline.plan.RATES):",
        *(f"- {name}: {value:.4g} ({source})" for name, (value, source) in RATES.items()),
    ]
    return "\n".join(lines) + "\n"


def plan(cluster: str, profile: str | None, params: str = "params.yaml", gpus: int = 8, root: str = ".") -> str:
    """`vkt plan`: the table for experiments/<profile>.yaml (or `params`) on the cluster file `cluster`."""
    if gpus < 1:
        raise ValueError(f"vkt plan --gpus: expected at least 1 GPU, got {gpus}")
    loaded = load_params(params_file(profile, params, root))
    return render(plan_rows(loaded, dvc_stages(root), load_cluster(cluster, root)), gpus)
