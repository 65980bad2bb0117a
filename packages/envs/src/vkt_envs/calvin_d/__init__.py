"""The real CALVIN, environment D (calvin_env on PyBullet), for Table 1's Calvin column as the paper measures it:
CALVIN D -> D under CALVIN's own evaluation. Available only where calvin_env is installed from its repository
(`pip install -e <calvin_env>`, docs/calvin.md); never a default dependency.

    from vkt_envs.calvin_d import make_env
    env = make_env(dataset="task_D_D/validation", annotations=".../new_playtable_validation.yaml")
    env = make_env()                         # composed from calvin_env's own configuration, no dataset needed

Its data is not recorded here: `prepare calvin_d` imports CALVIN's task_D_D/training with the `calvin` importer
(`record_dataset`), and a real-CALVIN run pretrains on it and fits its heads for `calvin_d`
(experiments/paper-calvin.yaml). The evaluation is CALVIN's: its evaluation sequences
(`sequences`), its oracle, its validation phrasings, 360 steps a subtask, the average length (`evaluation`).

modules: config (its options), sequences (CALVIN's conditions, task rules and sequence generator), env (the Env),
evaluation (the protocol).
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

from vkt_core.configs import config_from_mapping
from vkt_envs.calvin_d.config import CalvinDConfig
from vkt_envs.registry import Environment
from vkt_envs.seeds import DEMONSTRATION, VALIDATION

__all__ = ["ENVIRONMENT", "CalvinDConfig", "evaluate_protocol", "make_env", "make_expert", "record_dataset"]


def make_env(**options: Any):
    """A `CalvinDEnv`; `options` are `CalvinDConfig` fields (dataset, cameras, annotations, max_steps, egl, task)."""
    from vkt_envs.calvin_d.env import CalvinDEnv, require_calvin_env

    require_calvin_env()
    return CalvinDEnv(config_from_mapping(CalvinDConfig, options, "calvin_d options"))


def make_expert(env):
    raise ValueError(
        "calvin_d has no scripted expert: its demonstrations are CALVIN's own, the calvin_dataset import of "
        "task_D_D/training"
    )


def record_dataset(
    env, tasks=(), demos_per_task: int = 10, seed: int = 0, n_points: int = 100, skip: int = 0, seeds=DEMONSTRATION
):
    """CALVIN's own demonstrations: the `calvin` import of the split that the environment's `training` option
    names (held-out ones, `seeds` VALIDATION: of its `dataset` split, task_D_D/validation), one episode per
    annotated window, labelled calvin_d, chains from the calvin_panda spec, the camera and base pose of the split's
    merged_config.yaml; the first `demos_per_task` of them. `tasks` and `seed` are unused: CALVIN's data has none."""
    from vkt_data.importers.calvin_dataset import CalvinDatasetConfig, calvin_episodes
    from vkt_envs.calvin_d.env import ROBOT

    option, split = ("dataset", env.config.dataset) if seeds == VALIDATION else ("training", env.config.training)
    if split is None or not Path(split).is_dir():
        raise ValueError(
            f"calvin_d: its demonstrations are CALVIN's splits, and {option} is {split!r}: set the environment's "
            f"{'options.dataset' if option == 'dataset' else 'record_options.training'} to the task_D_D folder's "
            f"{'validation' if option == 'dataset' else 'training'} split (docs/calvin.md)"
        )
    ids, load = calvin_episodes(split, n_points, CalvinDatasetConfig(robot=ROBOT, env="calvin_d"))
    for index in range(skip, min(demos_per_task, len(ids))):
        yield index, load(index)


def evaluate_protocol(make_env, make_policy, tasks, episodes: int, start_seed: int, workers=None, max_steps=None):
    """CALVIN's evaluation: the `episodes` sequences of CALVIN's generator for that count (1000: CALVIN's own).
    CALVIN's sequences do not depend on a seed, so `start_seed` and `tasks` are unused."""
    from vkt_envs.calvin_d.evaluation import evaluate_sequences, sequence_record
    from vkt_envs.calvin_d.sequences import evaluation_sequences

    results = evaluate_sequences(make_env, make_policy, episodes, workers, max_steps)
    return sequence_record(results, [condition for condition, _ in evaluation_sequences(episodes)])


ENVIRONMENT = Environment("calvin_d", make_env, make_expert, CalvinDConfig, evaluate_protocol, record_dataset)
