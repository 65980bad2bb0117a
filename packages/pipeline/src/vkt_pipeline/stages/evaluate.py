"""Stage `evaluate`: a deployed policy in its environment under that environment's protocol, one JSON record
per run (seeds start_seed + 100000 x run + i). Records already written are kept (a killed stage resumes)."""

from __future__ import annotations

import json
import logging
import os
import subprocess
import tempfile

from vkt_envs.evaluation import evaluate_tasks
from vkt_envs.registry import environment_module
from vkt_pipeline.params import Params
from vkt_pipeline.policies import LoadPolicy
from vkt_pipeline.workspace import eval_record, policy_dir

log = logging.getLogger(__name__)


def git_revision() -> str:
    try:
        return subprocess.run(["git", "rev-parse", "HEAD"], capture_output=True, text=True, check=True).stdout.strip()
    except (OSError, subprocess.CalledProcessError):
        return "unknown"


def evaluate(params: Params, policy_name: str, workers: int | None = None) -> list[dict]:
    env = params.policy_env(policy_name)
    settings = params.environments[env]
    module = environment_module(settings.env)
    make_env = _EnvFactory(settings.env, settings.options)
    make_policy = LoadPolicy(str(policy_dir(policy_name)), params.execution)
    protocol = getattr(module, "evaluate_protocol", evaluate_tasks)
    probe = make_env()
    tasks = list(settings.tasks or probe.tasks)
    probe.close()
    records = []
    for run in range(settings.eval_runs):
        path = eval_record(policy_name, run)
        if path.is_file():
            records.append(json.loads(path.read_text()))
            continue
        start = settings.eval_start_seed + 100_000 * run
        processes = workers or settings.eval_workers
        result = protocol(
            make_env, make_policy, tasks, settings.eval_episodes, start, processes, settings.eval_max_steps
        )
        record = {
            "policy": policy_name,
            "env": env,
            "run": run,
            "start_seed": start,
            "git": git_revision(),
            **result,
        }
        _write_json(path, record)
        records.append(record)
        log.info("evaluate %s run %d: %s = %.3f", policy_name, run, result["metric"], result["value"])
    return records


class _EnvFactory:
    """Picklable: builds the environment inside each worker process."""

    def __init__(self, env: str, options: dict):
        self.env, self.options = env, dict(options)

    def __call__(self):
        return environment_module(self.env).make_env(**self.options)


def _write_json(path, record: dict) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.stem}.", suffix=".json")
    with os.fdopen(fd, "w") as f:
        json.dump(record, f, indent=2)
    os.replace(tmp, path)
