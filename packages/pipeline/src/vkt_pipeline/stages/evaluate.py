"""Stage `evaluate`: a deployed policy in its environment under that environment's protocol, one JSON record
per repeat (the paper's "independent runs"; seeds eval_start_seed + 100000 x repeat + i, every one an evaluation
seed of `vkt_envs.seeds`, which no demonstration uses). `vkt rollout` runs the same protocol ad hoc: any policy
folder, any seeds, tasks and episode count, outside DVC.

Resumable: results/eval/<policy>/evaluate.json records the settings the repeats are made with (params.execution,
the environment's entry, a digest of the policy's files) and whether all repeats finished. A start with the same
settings keeps the finished repeats (a killed stage resumes), and a repeat under way keeps its finished episodes in
repeat_<k>.partial.pkl (`vkt_envs.evaluation.episode_journal`) and goes on after them; repeats made with other settings
are refused, naming what changed, unless `fresh` (evaluate again from nothing) or `restart_if_changed`: what `dvc
repro` runs (its output is persistent, so DVC no longer empties the folder), which starts fresh instead, and also
when every repeat had finished, since DVC reruns a finished stage only when its code, inputs or parameters changed.

After the repeats, the held-out errors of every replicate on the environment's validation split (`vkt_pipeline.
held_out`: action L1, and VKT's forecast chain EMD per step) go to results/eval/<policy>/held_out.json, measured
again at every start (they take seconds and draw nothing at random)."""

from __future__ import annotations

import hashlib
import json
import logging
import subprocess
from dataclasses import asdict
from pathlib import Path

from vkt_core.evaluation import EvaluationRecord
from vkt_core.records import read_record, write_record
from vkt_envs.evaluation import (
    check_limits,
    episode_journal,
    in_shared_worker,
    shared_workers,
)
from vkt_envs.registry import EnvFactory, environment
from vkt_envs.seeds import DEMONSTRATION, EVALUATION, VALIDATION, evaluation_seed
from vkt_pipeline.device import run_device
from vkt_pipeline.held_out_policies import held_out_errors
from vkt_pipeline.params import Params
from vkt_pipeline.persistence import PersistentOutput
from vkt_pipeline.policies import POLICY_FILE, LoadPolicy, replicate_folder, replicate_folders
from vkt_pipeline.workspace import eval_record, held_out_record, policy_dir

log = logging.getLogger(__name__)
ADHOC_START_SEED = EVALUATION.start + 5_000_000  # `vkt rollout`'s default: far from the evaluate stage's
RECORD = "evaluate.json"  # beside the runs: {"settings": evaluation_settings(...), "finished": bool}


def git_revision() -> str:
    try:
        return subprocess.run(["git", "rev-parse", "HEAD"], capture_output=True, text=True, check=True).stdout.strip()
    except (OSError, subprocess.CalledProcessError):
        return "unknown"


def evaluate(
    params: Params,
    policy_name: str,
    workers: int | None = None,
    fresh: bool = False,
    restart_if_changed: bool = False,
) -> list[dict]:
    run_device(params)  # the policies run on it, in every worker
    env = params.policy_env(policy_name)
    settings = params.environments[env]
    if not (policy_dir(policy_name) / POLICY_FILE).is_file():
        raise FileNotFoundError(
            f"{policy_dir(policy_name) / POLICY_FILE} not found: not a policy folder (run its fit stage first)"
        )
    folder = eval_record(policy_name, 0).parent
    wanted = evaluation_settings(params, policy_name)
    seeds, repeats = params.replicates(policy_name), params.eval_repeats(policy_name)
    _start(policy_name, folder, wanted, repeats * len(seeds), fresh, restart_if_changed)
    records = []
    with shared_workers(workers or settings.eval_workers):  # one pool for every repeat: workers built once
        for index, (seed, repeat) in enumerate((s, r) for s in seeds for r in range(repeats)):
            path = eval_record(policy_name, index)
            if path.is_file():
                records.append(read_record(path))
                continue
            start = evaluation_seed(settings.eval_start_seed + 100_000 * repeat)  # every replicate: the same seeds
            evaluation_seed(start + settings.eval_episodes - 1)  # and the repeat's last seed
            replicate = replicate_policy(params, policy_name, seed)
            with episode_journal(partial_record(path)):  # a repeat stopped midway resumes after its finished episodes
                result = run_protocol(params, env, replicate, settings.eval_episodes, start, workers)
            record = {"policy": policy_name, "env": env, "repeat": index, "train_seed": seed, "start_seed": start}
            record |= {"git": git_revision(), **result.to_json()}
            write_record(path, record)
            partial_record(path).unlink(missing_ok=True)
            records.append(record)
            log.info("evaluate %s repeat %d: %s = %.3f", policy_name, index, result.metric, result.value)
        count = workers or settings.eval_workers  # in a worker of the repeats' pool: it imported what a policy needs
        folders = [replicate_policy(params, policy_name, s) for s in seeds]
        errors = [in_shared_worker(held_out_errors, params, f, env, workers=count) for f in folders]
    replicates = [{"train_seed": s, **e} for s, e in zip(seeds, errors, strict=True)]
    write_record(held_out_record(policy_name), {"policy": policy_name, "env": env, "replicates": replicates})
    _output(policy_name, folder).write(wanted, finished=True)
    return records


def partial_record(path: Path) -> Path:
    """The finished episodes of the repeat whose record is `path`, while it is under way (`episode_journal`)."""
    return path.with_name(f"{path.stem}.partial.pkl")


def replicate_policy(params: Params, policy_name: str, seed: int) -> Path:
    """The policy folder of one replicate: an image-free baseline's seed_<s>/, else the policy's own folder."""
    folder = policy_dir(policy_name)
    return folder / replicate_folder(seed) if policy_name in params.image_free_policies else folder


def evaluation_settings(params: Params, policy_name: str) -> dict:
    """What the repeats of results/eval/<policy_name> are made from, as JSON gives it back."""
    settings = {
        "execution": asdict(params.execution),
        "environment": asdict(params.environments[params.policy_env(policy_name)]),
        "repeats": params.eval_repeats(policy_name),
        "policy": policy_digest(policy_dir(policy_name)),
    }
    return json.loads(json.dumps(settings))


def policy_digest(folder: Path) -> str:
    """SHA-256 (its first 16 hex digits) of the policy's files (names and bytes; not the training log
    metrics.json, whose timings differ from run to run) and of the weights of the backbone checkpoint its
    policy.json names (a BCT policy's weights live there): another fit, or another backbone, another digest."""
    digest = hashlib.sha256()
    files = sorted(p for p in folder.rglob("*") if p.is_file() and p.name != "metrics.json")
    description = read_record(folder / POLICY_FILE)
    backbone = description.get("backbone_checkpoint") if isinstance(description, dict) else None
    if backbone is not None and (Path(backbone) / "model.safetensors").is_file():
        files.append(Path(backbone) / "model.safetensors")
    for path in files:
        digest.update(f"{path.relative_to(folder) if path.is_relative_to(folder) else path}\n".encode())
        with path.open("rb") as f:
            digest.update(hashlib.file_digest(f, "sha256").digest())
    return digest.hexdigest()[:16]


def _start(policy_name: str, folder: Path, wanted: dict, records: int, fresh: bool, restart_if_changed: bool) -> None:
    """Decide which finished repeats of `folder` to keep, delete the rest and mark the evaluation as under way."""
    output = _output(policy_name, folder)
    done = sum(eval_record(policy_name, k).is_file() for k in range(records))
    if (reason := output.restart_reason(wanted, done, fresh, restart_if_changed)) is not None:
        log.info("evaluate %s: evaluating %s again from the start: %s", policy_name, folder, reason)
        keep = set()
    else:
        paths = [eval_record(policy_name, k) for k in range(records)]
        keep = {name for path in paths for name in (path.name, partial_record(path).name)}
        if done:
            log.info("evaluate %s: resuming %s, keeping its %d finished repeats", policy_name, folder, done)
    output.begin(wanted, keep)


def _output(policy_name: str, folder: Path) -> PersistentOutput:
    return PersistentOutput(folder, RECORD, f"evaluate {policy_name}", "repeats", "made")


def run_protocol(
    params: Params,
    env: str,
    folder: Path,
    episodes: int,
    start_seed: int,
    workers: int | None = None,
    tasks: list[str] | None = None,
    max_steps: int | None = None,
) -> EvaluationRecord:
    """The policy in `folder` under environment `env`'s protocol: `episodes` per task from `start_seed` on."""
    check_limits(episodes, max_steps, workers)
    if twice := sorted({task for task in tasks or () if list(tasks).count(task) > 1}):
        raise ValueError(f"{env}: tasks {twice} given more than once; name each task once (each runs the same seeds)")
    settings = params.environments[env]
    if not (folder / POLICY_FILE).is_file():
        raise FileNotFoundError(f"{folder / POLICY_FILE} not found: not a policy folder (run its fit stage first)")
    entry = environment(settings.env)
    make_env = EnvFactory(settings.env, settings.options)
    probe = make_env()
    known = list(settings.tasks or probe.tasks)
    probe.close()
    unknown = sorted(set(tasks or ()) - set(probe.tasks))
    if unknown:
        raise ValueError(f"{env}: unknown tasks {unknown}; expected some of {list(probe.tasks)}")
    return entry.protocol(
        make_env,
        LoadPolicy(str(folder), params.execution, params.device),
        list(tasks or known),
        episodes,
        start_seed,
        workers or settings.eval_workers,
        max_steps if max_steps is not None else settings.eval_max_steps,
    )


def evaluate_adhoc(
    params: Params,
    policy: str,
    env: str | None = None,
    episodes: int = 10,
    start_seed: int = ADHOC_START_SEED,
    workers: int | None = None,
    tasks: list[str] | None = None,
    max_steps: int | None = None,
    out: Path | None = None,
) -> dict:
    """`vkt rollout`: any policy (a name of params.yaml or a policy folder) on seeds of your choosing, outside DVC;
    the default seeds are evaluation seeds far from those the pipeline's evaluate stage uses (seeds outside the
    evaluation range are run too, with a warning saying whether demonstrations may have been recorded on them)."""
    run_device(params)
    if start_seed < DEMONSTRATION.stop:
        log.warning("vkt rollout: seed %d is a demonstration seed (vkt_envs.seeds): the policy may have been shown "
                    "its layout", start_seed)  # fmt: skip
    elif start_seed in VALIDATION:
        log.warning("vkt rollout: seed %d is a validation seed (vkt_envs.seeds): held-out demonstrations, on which "
                    "nothing trains, were recorded on it; the evaluate stage never uses it", start_seed)  # fmt: skip
    elif start_seed >= VALIDATION.stop:
        log.warning("vkt rollout: seed %d lies beyond every seed range of vkt_envs.seeds: no demonstration used it, "
                    "nor does the evaluate stage", start_seed)  # fmt: skip
    folder = Path(policy) if Path(policy, POLICY_FILE).is_file() else policy_dir(policy)
    if not (folder / POLICY_FILE).is_file():
        raise FileNotFoundError(f"no policy {policy!r}: neither a policy folder nor a built policy of params.yaml")
    fitted = read_record(folder / POLICY_FILE)["env"]
    env = fitted if env is None else env
    named = folder
    folder, *others = replicate_folders(named)
    if others:
        log.info("vkt rollout: %s holds %d replicates; evaluating the first, %s", policy, 1 + len(others), folder)
    if env not in params.environments:
        raise ValueError(f"unknown environment {env!r}; params.yaml has {sorted(params.environments)}")
    own = params.environments.get(fitted)
    if env != fitted and (own is None or own.env != params.environments[env].env):  # another simulator's actions
        raise ValueError(f"policy {policy} was fitted for environment {fitted!r}, not {env!r}: it acts in "
                         f"{fitted}'s action space (--env {fitted}, or one of the same simulator)")  # fmt: skip
    result = run_protocol(params, env, folder, episodes, start_seed, workers, tasks, max_steps)
    record = {"policy": str(named), "env": env, "start_seed": start_seed, "git": git_revision(), **result.to_json()}
    if out is not None:
        write_record(Path(out), record)
    return record
