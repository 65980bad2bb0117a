"""Stage `prepare`: record an environment's demonstrations with its scripted experts into the episode store.

Resumable: episodes already in data/<env>/ are kept, and recording continues with the next index.
"""

from __future__ import annotations

import logging

from vkt_data.store import finished_episodes, write_episode
from vkt_envs.recording import record_tasks
from vkt_envs.registry import environment_module
from vkt_pipeline.params import Params
from vkt_pipeline.workspace import data_dir

log = logging.getLogger(__name__)


def prepare(params: Params, env_name: str) -> int:
    """Record data/<env_name>/; returns the number of episodes it holds."""
    if env_name not in params.environments:
        raise ValueError(f"unknown environment {env_name!r}; params.yaml has {sorted(params.environments)}")
    settings = params.environments[env_name]
    module = environment_module(settings.env)
    env = module.make_env(**{**settings.options, **settings.record_options})
    out = data_dir(env_name)
    done = finished_episodes(out)
    tasks = settings.tasks or env.tasks
    n_points = params.samples.get("n_points", 50)
    try:
        if hasattr(module, "record_dataset") and settings.recording == "environment":  # play, macro actions
            episodes = module.record_dataset(env, tasks, settings.demos_per_task, params.seed, n_points, skip=done)
        else:
            episodes = record_tasks(
                env, module.make_expert, tasks, settings.demos_per_task, params.seed, n_points, skip=done
            )
        for index, episode in episodes:
            write_episode(out, index, episode)
    finally:
        env.close()
    total = finished_episodes(out)
    log.info("prepare %s: %d episodes in %s (%d were already there)", env_name, total, out, done)
    return total
