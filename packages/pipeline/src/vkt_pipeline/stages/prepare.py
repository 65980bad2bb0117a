"""Stage `prepare`: record an environment's demonstrations with its scripted experts into the episode store.

Resumable: data/<env>/prepare.json records the settings the episodes are recorded with (the seed, the chain's
points, the environment's entry of params.yaml but its evaluation fields) and whether the recording finished. A
start with the same settings keeps the finished episodes and records the next ones (deleting what a kill left
half-written). Episodes recorded with other settings are refused, naming what changed, unless `fresh` (record again
from nothing) or `restart_if_changed`: what `dvc repro` runs (its output is persistent, so DVC no longer empties
the folder), which starts fresh instead, and also when the recording had finished, since DVC reruns a finished
stage only when its code, inputs or parameters changed.

Beside them, data/validation/<env> holds the held-out demonstrations (validation_demos_per_task per task), recorded
the same way from seeds of their own (`vkt_envs.seeds.VALIDATION`: no training or evaluation seed), resumable the
same way with a record of their own. No stage trains on them; the evaluate stages measure held-out errors there.
"""

from __future__ import annotations

import json
import logging
from collections.abc import Sequence
from dataclasses import asdict
from pathlib import Path

from vkt_data.store import finished_episodes, write_episode
from vkt_envs.recording import expert_rollout, record_tasks
from vkt_envs.registry import Environment, environment
from vkt_envs.seeds import DEMONSTRATION, VALIDATION
from vkt_pipeline.entries import EnvironmentParams
from vkt_pipeline.params import Params
from vkt_pipeline.persistence import PersistentOutput
from vkt_pipeline.workspace import data_dir, validation_dir

log = logging.getLogger(__name__)
RECORD = "prepare.json"  # beside the episodes: {"settings": recording_settings(...), "finished": bool}


def recording_settings(params: Params, env_name: str, held_out: bool = False) -> dict:
    """What the episodes of data/<env_name> (`held_out`: of data/validation/<env_name>) are made from, as JSON gives
    it back: the seed, the chain's points and the environment's entry but its eval_* and validation_* fields (a
    changed evaluation setting then records the same episodes and the same record, so DVC sees data/<env>
    unchanged and trains nothing again); the held-out split's demos_per_task is its validation_demos_per_task."""
    entry = asdict(params.environments[env_name])
    environment = {k: v for k, v in entry.items() if not k.startswith(("eval_", "validation_"))}
    settings = {"seed": params.seed, "n_points": params.samples.n_points, "environment": environment}
    if held_out:
        settings |= {"seeds": "validation"}
        environment["demos_per_task"] = entry["validation_demos_per_task"]
    return json.loads(json.dumps(settings))


def prepare(params: Params, env_name: str, fresh: bool = False, restart_if_changed: bool = False) -> int:
    """Record data/<env_name>/ and its held-out split data/validation/<env_name>/; returns the number of episodes
    the former holds."""
    if env_name not in params.environments:
        raise ValueError(f"unknown environment {env_name!r}; params.yaml has {sorted(params.environments)}")
    total = _record(params, env_name, False, fresh, restart_if_changed)
    _record(params, env_name, True, fresh, restart_if_changed)
    return total


def _record(params: Params, env_name: str, held_out: bool, fresh: bool, restart_if_changed: bool) -> int:
    """The demonstrations of data/<env_name> (`held_out`: data/validation/<env_name>, from VALIDATION seeds)."""
    settings = params.environments[env_name]
    out = validation_dir(env_name) if held_out else data_dir(env_name)
    wanted = recording_settings(params, env_name, held_out)
    demos, seeds = wanted["environment"]["demos_per_task"], VALIDATION if held_out else DEMONSTRATION
    done = _output(env_name, out, held_out).start_episodes(wanted, fresh, restart_if_changed, "recording")
    entry = environment(settings.env)
    env = entry.make_env(**{**settings.options, **settings.record_options})
    tasks = recorded_tasks(settings, entry, env.tasks)
    n_points = wanted["n_points"]
    try:
        if own_recording(settings, entry):  # play, macro actions
            episodes = entry.record_dataset(env, tasks, demos, params.seed, n_points, skip=done, seeds=seeds)
        else:
            rollout = expert_rollout(entry.make_expert)
            episodes = record_tasks(env, rollout, tasks, demos, params.seed, n_points, done, seeds)
        for index, episode in episodes:
            write_episode(out, index, episode)
    finally:
        env.close()
    _output(env_name, out, held_out).write(wanted, finished=True)
    total = finished_episodes(out)
    log.info("prepare %s: %d episodes in %s (%d were already there)", env_name, total, out, done)
    return total


def own_recording(settings: EnvironmentParams, entry: Environment) -> bool:
    """Whether the environment records its own demonstrations (play, macro actions), not its expert's."""
    return entry.record_dataset is not None and settings.recording == "environment"


def recorded_tasks(settings: EnvironmentParams, entry: Environment, env_tasks: Sequence[str]) -> tuple[str, ...]:
    """The tasks `prepare` records demos_per_task demonstrations of each: its own recording's where it names them
    (Calvin's play), else those params list, else the environment's."""
    if own_recording(settings, entry) and entry.recorded_tasks:
        return entry.recorded_tasks
    return tuple(settings.tasks or env_tasks)


def _output(env_name: str, out: Path, held_out: bool) -> PersistentOutput:
    stage = f"prepare {env_name}" + (" (held-out split)" if held_out else "")
    return PersistentOutput(out, RECORD, stage, "episodes", "recorded")
