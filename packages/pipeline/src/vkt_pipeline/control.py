"""Positive controls (`vkt control ENV`, `benchmarks/closed_loop.py ENV`): can a learned policy succeed in closed
loop at all, through the pipeline's own code?

For one environment, one task: record enough expert demonstrations, pretrain a specialized VKT (chains only) and
BCT on them, fit VKT's head, fit the image-free reference, and evaluate all of them and the expert on seeded
episodes that were never demonstrated (evaluation seeds, `vkt_envs.seeds`), and measure each learned policy's
held-out action L1 on demonstrations of their own (validation seeds), so offline error stands beside success.
Every step is the pipeline's stage
function on a parameter set composed from params.yaml (the default profile) and that environment's entry of
controls.yaml, which is the one home of the controls' settings; so the samples, policies and
evaluator are exactly those of `dvc repro`. The work folder (controls/<env>/ by default) holds data/, runs/ and
results/ as the pipeline lays them out; a killed control keeps its episodes and checkpoints and resumes from them. One
evaluation episode of the better learned policy is filmed (its predicted chain drawn) and saved with a strip of
its frames as control_<env>.png: its first successful episode, or its first episode when none succeeded.
"""

from __future__ import annotations

import contextlib
import logging
import os
import time
from collections.abc import Iterator
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Literal

import numpy as np
import yaml

from vkt_core.configs import ConfigError, config_from_mapping, positive_integers, require
from vkt_core.evaluation import EvaluationRecord
from vkt_core.records import read_record, write_record
from vkt_pipeline.params import Params
from vkt_pipeline.profiles import load_params, narrowed

log = logging.getLogger(__name__)

CONTROLS = Path("controls.yaml")
METHODS = ("vkt", "bct")


@dataclass(frozen=True)
class ControlParams:
    """One environment's control (an entry of controls.yaml)."""

    task: str  # the one task recorded and evaluated
    demos: int  # expert demonstrations of it
    episodes: int  # evaluation episodes (never demonstrated)
    pretrain_steps: int  # VKT and BCT pretraining steps
    head_steps: int  # VKT head fitting steps
    target: float  # the success rate the better learned policy should reach (the target)
    # "episodes": one task per episode (evaluate_tasks); "environment": the environment's own protocol
    protocol: Literal["episodes", "environment"] = "episodes"
    recording: str = "environment"  # params' environments.<env>.recording: "per_task" records demos of the task
    record_options: dict | None = None  # over the environment's record_options (Calvin: training phrasings)
    max_steps: int | None = None  # evaluation step limit (None: the environment's own)
    validation_demos: int | None = None  # held-out demonstrations of the task (None: params.yaml's per task)
    batch_size: int | None = None  # pretraining and head batch size (None: params.yaml's)

    @classmethod
    def parse(cls, raw, path: str) -> ControlParams:
        """An entry of controls.yaml, named by `path` (`controls.yaml:kuka`) where a setting is wrong."""
        control = config_from_mapping(cls, raw, path)  # names, required fields, types
        positive_integers(raw, ("demos", "episodes", "pretrain_steps", "head_steps"), path)
        positive_integers(raw, ("max_steps", "batch_size", "validation_demos"), path, optional=True)  # null: params'
        require(0 <= control.target <= 1, f"{path}.target", "a success rate in [0, 1]", control.target)
        return control


def load_control(env: str, controls: Path = CONTROLS) -> ControlParams:
    if not controls.is_file():
        raise FileNotFoundError(f"{controls} not found: it holds every environment's control settings")
    try:
        raw = yaml.safe_load(controls.read_text()) or {}
    except yaml.YAMLError as err:
        mark = getattr(err, "problem_mark", None)
        where = f" at line {mark.line + 1}, column {mark.column + 1}" if mark else ""
        raise ConfigError(f"{controls}: not valid YAML{where}: {getattr(err, 'problem', None) or err}") from err
    if env not in raw:
        raise ValueError(f"no control for environment {env!r} in {controls} (it has {sorted(raw)})")
    return ControlParams.parse(raw[env], f"{controls}:{env}")


def control_params(base: Params, env: str, control: ControlParams) -> Params:
    """params.yaml narrowed to one environment and one task, with the control's counts and two backbones."""
    environment = {"tasks": [control.task], "demos_per_task": control.demos, "eval_repeats": 1,
                   "eval_episodes": control.episodes, "recording": control.recording,
                   "record_options": control.record_options or {}}  # fmt: skip
    if control.max_steps is not None:
        environment["eval_max_steps"] = control.max_steps
    if control.validation_demos is not None:
        environment["validation_demos_per_task"] = control.validation_demos
    batch = {} if control.batch_size is None else {"batch_size": control.batch_size}
    changes = {
        "environments": {env: environment},
        "pretrain": {
            "train": {"steps": control.pretrain_steps, "keep_steps": [], **batch},
            "runs": {f"{m}_control": {"variant": m, "envs": [env]} for m in METHODS},
        },
        "heads": {"train": {"steps": control.head_steps, **batch}},
        "policies": {f"{m}_control-{env}": {"backbone": f"{m}_control", "env": env} for m in METHODS},
    }
    if isinstance(base.raw.get("image_free"), dict) and "seeds" in base.raw["image_free"]:
        changes["image_free"] = {"seeds": None}  # one image-free fit, on the profile's seed, as the backbones
    return narrowed(base, env, changes, f"params.yaml + {CONTROLS}:{env}")


@contextlib.contextmanager
def _inside(folder: Path) -> Iterator[None]:
    """Run with `folder` as the workspace root (the stages read and write relative to it)."""
    folder.mkdir(parents=True, exist_ok=True)
    before = Path.cwd()
    os.chdir(folder)
    try:
        yield
    finally:
        os.chdir(before)


def run_control(
    env: str, folder: Path | None = None, params_file: Path = Path("params.yaml"), controls: Path = CONTROLS
) -> dict:
    """The control of `env` in `folder` (default controls/<env>); returns and writes its record."""
    from vkt_envs.evaluation import evaluate_tasks
    from vkt_envs.registry import EnvFactory, environment
    from vkt_pipeline.device import run_device
    from vkt_pipeline.policies import LoadPolicy, replicate_folders
    from vkt_pipeline.stages.fit_head import fit_head
    from vkt_pipeline.stages.image_free import image_free
    from vkt_pipeline.stages.prepare import prepare
    from vkt_pipeline.stages.pretrain import pretrain
    from vkt_pipeline.workspace import policy_dir

    control = load_control(env, controls)
    params = control_params(load_params(params_file), env, control)
    run_device(params)  # before any recording: the networks train and run on it
    folder = (folder or Path("controls") / env).resolve()
    settings = params.environments[env]
    policies = {"vkt": f"vkt_control-{env}", "bct": f"bct_control-{env}", "image_free": f"image_free-{env}"}
    minutes: dict[str, float] = {}
    with _inside(folder):
        started = time.perf_counter()
        demos = prepare(params, env)
        minutes["record"] = (time.perf_counter() - started) / 60
        for method in METHODS:
            started = time.perf_counter()
            pretrain(params, f"{method}_control")
            fit_head(params, policies[method])
            minutes[f"train_{method}"] = (time.perf_counter() - started) / 60
        started = time.perf_counter()
        image_free(params, env)
        minutes["train_image_free"] = (time.perf_counter() - started) / 60
        entry = environment(settings.env)
        start = settings.eval_start_seed
        tasks = [control.task]

        def protocol(make_policy) -> EvaluationRecord:
            run = entry.protocol if control.protocol == "environment" else evaluate_tasks
            make_env = EnvFactory(settings.env, settings.options)
            return run(make_env, make_policy, tasks, control.episodes, start, settings.eval_workers, control.max_steps)

        results, started = {}, time.perf_counter()
        for method, name in policies.items():
            (replicate,) = replicate_folders(policy_dir(name))  # the control trains one seed of each
            results[method] = protocol(LoadPolicy(str(replicate), params.execution, params.device))
        results["expert"] = protocol(entry.make_expert)
        minutes["evaluate"] = (time.perf_counter() - started) / 60
        fit = {m: training_l1(params, env, policy_dir(policies[m])) for m in METHODS}
        held_out = {m: held_out_l1(params, env, policy_dir(name)) for m, name in policies.items()}
        best = max(METHODS, key=lambda m: results[m].value)
        wins = [e["seed"] for e in results[best].episodes if e["success"]]
        filmed = wins[0] if wins else start  # a success where there is one, so a reader sees the policy work
        strip = film(params, env, policy_dir(policies[best]), control, filmed, Path(f"control_{env}.png"))
    record = {
        "env": env,
        "control": asdict(control),
        "demonstrations": demos,
        "evaluation_seeds": [start, start + control.episodes - 1],
        "metric": results["vkt"].metric,
        **{f"success_{m}": results[m].value for m in results},
        **{f"train_l1_{m}": fit[m] for m in METHODS},
        **{f"held_out_l1_{m}": held_out[m] for m in policies},
        "best_learned": best,
        "target_met": results[best].value >= control.target,
        "minutes": minutes,
        "filmed": str(folder / strip),
        "episodes": {m: list(r.episodes) for m, r in results.items()},
    }
    write_record(folder / "control.json", record)
    return record


def training_l1(params: Params, env: str, folder: Path, samples: int = 256) -> float:
    """Mean action L1 (the environment's units) of the policy in `folder` on training frames: evenly spaced samples
    of its own demonstrations, without augmentation. Near zero here but failing in closed loop points at
    deployment or compounding errors; large here, at fitting."""
    import torch
    from torch.utils.data import Subset

    from vkt_heads import validation_l1
    from vkt_pipeline.policies import build_model
    from vkt_pipeline.stages.pretrain import datasets

    chain = params.runs[read_record(folder / "policy.json")["backbone"]].chain
    (data,) = datasets(params, (env,), params.seed, chain=chain, augment=False)
    picks = np.linspace(0, len(data) - 1, min(samples, len(data))).round().astype(int).tolist()
    with torch.no_grad():
        return float(validation_l1(build_model(folder), Subset(data, picks)).mean())


def held_out_l1(params: Params, env: str, policy: Path) -> float:
    """Mean held-out action L1 (`vkt_pipeline.held_out`: z units of the training actions, lower is better) of the
    one replicate in the policy folder `policy`, over the episodes of data/validation/<env> (the mean of each
    episode's steps, then over episodes), so a control's offline error stands beside its closed-loop success."""
    from vkt_pipeline.held_out_policies import held_out_errors
    from vkt_pipeline.policies import replicate_folders

    (replicate,) = replicate_folders(policy)
    rows = held_out_errors(params, replicate, env)["episodes"]
    return float(np.mean([row["action_l1"] for row in rows]))


def film(params: Params, env: str, folder: Path, control: ControlParams, seed: int, strip: Path) -> Path:
    """One evaluation episode of the policy in `folder`, filmed with its predicted chain drawn (an MP4 beside
    the strip), and a strip of 8 of its frames; returns the strip's path."""
    from vkt_envs.evaluation import rollout
    from vkt_envs.registry import EnvFactory
    from vkt_pipeline.policies import LoadPolicy

    settings = params.environments[env]
    environment = EnvFactory(settings.env, settings.options)()
    try:
        policy = LoadPolicy(str(folder), params.execution, params.device)(environment)
        video = strip.with_suffix(".mp4")
        result = rollout(environment, policy, seed, control.task, control.max_steps or environment.max_steps, video)
        frames = _read_video(video)
    finally:
        environment.close()
    picks = np.linspace(0, len(frames) - 1, min(8, len(frames))).round().astype(int)
    scale = max(1, 128 // frames[0].shape[0])  # small frames enlarged (nearest neighbour) so a reader can see
    big = [frames[i].repeat(scale, axis=0).repeat(scale, axis=1) for i in picks]
    row = np.concatenate([np.pad(f, ((2, 2), (2, 2), (0, 0)), constant_values=255) for f in big], axis=1)
    import imageio.v2 as imageio

    imageio.imwrite(strip, row)
    log.info("control %s: filmed seed %d (%s) into %s", env, seed, "success" if result.success else "failure", strip)
    return strip


def _read_video(path: Path) -> list[np.ndarray]:
    import imageio.v2 as imageio

    return list(imageio.mimread(path, memtest=False))


L1_FIELDS = ("train_l1_", "held_out_l1_")


def summary_lines(record: dict) -> list[str]:
    """The `name: value` lines of a control (benchmarks print these)."""
    lines = [f"{record['env']}_{name}: {record[name]:.3f}" for name in record if name.startswith("success_")]
    lines += [f"{record['env']}_{name}: {record[name]:.4f}" for name in record if name.startswith(L1_FIELDS)]
    lines += [f"{record['env']}_train_minutes: {sum(v for k, v in record['minutes'].items() if k != 'evaluate'):.1f}"]
    lines += [f"{record['env']}_evaluate_minutes: {record['minutes']['evaluate']:.1f}"]
    lines += [f"{record['env']}_target_met: {int(record['target_met'])}"]
    return lines
