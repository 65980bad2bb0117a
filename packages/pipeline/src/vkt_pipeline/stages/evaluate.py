"""Stage `evaluate`: a deployed policy in its environment under that environment's protocol, one JSON record
per run (seeds eval_start_seed + 100000 x run + i, every one an evaluation seed of `vkt_envs.seeds`, which no
demonstration uses). Records already written are kept (a killed stage resumes). `vkt eval` runs the same
protocol ad hoc: any policy folder, any seeds, tasks and episode count, outside DVC."""

from __future__ import annotations

import json
import logging
import os
import subprocess
import tempfile
from pathlib import Path

from vkt_envs.evaluation import evaluate_tasks
from vkt_envs.registry import environment_module
from vkt_envs.seeds import EVALUATION, evaluation_seed
from vkt_pipeline.params import Params
from vkt_pipeline.policies import POLICY_FILE, LoadPolicy
from vkt_pipeline.workspace import eval_record, policy_dir

log = logging.getLogger(__name__)
ADHOC_START_SEED = EVALUATION.start + 5_000_000  # `vkt eval`'s default: far from the evaluate stage's


def git_revision() -> str:
    try:
        return subprocess.run(["git", "rev-parse", "HEAD"], capture_output=True, text=True, check=True).stdout.strip()
    except (OSError, subprocess.CalledProcessError):
        return "unknown"


def evaluate(params: Params, policy_name: str, workers: int | None = None) -> list[dict]:
    env = params.policy_env(policy_name)
    settings = params.environments[env]
    records = []
    for run in range(settings.eval_runs):
        path = eval_record(policy_name, run)
        if path.is_file():
            records.append(json.loads(path.read_text()))
            continue
        start = evaluation_seed(settings.eval_start_seed + 100_000 * run)
        evaluation_seed(start + settings.eval_episodes - 1)  # and the run's last seed
        result = run_protocol(params, env, policy_dir(policy_name), settings.eval_episodes, start, workers)
        record = {"policy": policy_name, "env": env, "run": run, "start_seed": start, "git": git_revision(), **result}
        write_json(path, record)
        records.append(record)
        log.info("evaluate %s run %d: %s = %.3f", policy_name, run, result["metric"], result["value"])
    return records


def run_protocol(
    params: Params,
    env: str,
    folder: Path,
    episodes: int,
    start_seed: int,
    workers: int | None = None,
    tasks: list[str] | None = None,
    max_steps: int | None = None,
) -> dict:
    """The policy in `folder` under environment `env`'s protocol: `episodes` per task from `start_seed` on."""
    settings = params.environments[env]
    if not (folder / POLICY_FILE).is_file():
        raise FileNotFoundError(f"{folder / POLICY_FILE} not found: not a policy folder (run its fit stage first)")
    module = environment_module(settings.env)
    make_env = EnvFactory(settings.env, settings.options)
    probe = make_env()
    known = list(settings.tasks or probe.tasks)
    probe.close()
    unknown = sorted(set(tasks or ()) - set(probe.tasks))
    if unknown:
        raise ValueError(f"{env}: unknown tasks {unknown}; expected some of {list(probe.tasks)}")
    protocol = getattr(module, "evaluate_protocol", evaluate_tasks)
    return protocol(
        make_env,
        LoadPolicy(str(folder), params.execution),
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
    """`vkt eval`: any policy (a name of params.yaml or a policy folder) on seeds of your choosing, outside DVC;
    the default seeds are evaluation seeds far from those the pipeline's evaluate stage uses (seeds outside the
    evaluation range are run too, with a warning: demonstrations may have been recorded on them)."""
    if not EVALUATION.start <= start_seed < EVALUATION.stop:
        log.warning("vkt eval: seed %d is no evaluation seed (vkt_envs.seeds); demonstrations may use it", start_seed)
    folder = Path(policy) if Path(policy, POLICY_FILE).is_file() else policy_dir(policy)
    if env is None:
        if not (folder / POLICY_FILE).is_file():
            raise FileNotFoundError(f"no policy {policy!r}: neither a policy folder nor a built policy of params.yaml")
        env = json.loads((folder / POLICY_FILE).read_text())["env"]
    if env not in params.environments:
        raise ValueError(f"unknown environment {env!r}; params.yaml has {sorted(params.environments)}")
    result = run_protocol(params, env, folder, episodes, start_seed, workers, tasks, max_steps)
    record = {"policy": str(folder), "env": env, "start_seed": start_seed, "git": git_revision(), **result}
    if out is not None:
        write_json(Path(out), record)
    return record


class EnvFactory:
    """Picklable: builds the environment inside each worker process."""

    def __init__(self, env: str, options: dict):
        self.env, self.options = env, dict(options)

    def __call__(self):
        return environment_module(self.env).make_env(**self.options)


def write_json(path: Path, record: dict) -> None:
    """`record` as indented JSON at `path`, written to a temporary file and renamed."""
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.stem}.", suffix=".json")
    with os.fdopen(fd, "w") as f:
        json.dump(record, f, indent=2)
    os.replace(tmp, path)
