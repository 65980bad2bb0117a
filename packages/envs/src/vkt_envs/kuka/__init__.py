"""The Kuka pick-and-place (PyBullet): a stand-in for the paper's real Kuka LBR iiwa experiment.

The iiwa from pybullet_data with a WSG50 gripper (`robot`, spec `assets/iiwa_wsg50.yaml`) stands at the origin
before a table with two containers (a blue box and a red box) and objects named after the paper's YCB set
(crackers box, cup, ball, chips can, brick, tomato can, mustard bottle, sugar box, orange), laid out at random per
seed. Instructions read "put the cup into the blue box"; one of 18 tasks ("cup_into_blue_box"). The learner's
action is the pick pose and the place pose; the motion between is planned by IK (`env.motion`).

    from vkt_envs.kuka import make_env, make_expert
    from vkt_envs.kuka import record_dataset
    from vkt_envs.kuka.trials import evaluate_trials, summarize_trials
    from vkt_envs.registry import EnvFactory
    env = make_env(record_frames=True)                    # KukaConfig fields
    demos = [e for _, e in record_dataset(env)]           # the paper's 90: 5 per object-container pair
    results = evaluate_trials(EnvFactory("kuka"), make_policy)   # 65 trials; summarize_trials(results)["per_object"]

Measured with the scripted expert (2-core shared CPU): 65/65 trials (every object 7/7 or 8/8); the 90
demonstrations took 90 seeds (no failure to skip), about 82 frames each at frame_every=3, 2 s per demonstration
with 200 x 200 rendering; a pick and place is about 250 motion steps (0.6 s without rendering).
"""

from __future__ import annotations

from typing import Any

from vkt_core.configs import config_from_mapping
from vkt_envs.kuka.config import KukaConfig
from vkt_envs.registry import Environment
from vkt_envs.seeds import DEMONSTRATION

__all__ = ["ENVIRONMENT", "KukaConfig", "evaluate_protocol", "make_env", "make_expert", "record_dataset"]


def make_env(**options: Any):
    """A `KukaEnv`; `options` are `KukaConfig` fields (width, height, distractors, record_frames, ...)."""
    from vkt_envs.kuka.env import KukaEnv

    return KukaEnv(config_from_mapping(KukaConfig, options, "kuka options"))


def make_expert(env):
    """The scripted expert: one pick-and-place action from the simulator's state."""
    from vkt_envs.kuka.expert import KukaExpert

    return KukaExpert(env)


def record_dataset(
    env, tasks=(), demos_per_task: int = 5, seed: int = 0, n_points: int = 100, skip: int = 0, seeds=DEMONSTRATION
):
    """(index, episode): `demos_per_task` successful demonstrations of each object-container pair (the
    paper: 5 per pair, 90 in all), each one pick-and-place action with the frames of its motion, from seeds of
    `seeds` (the one recorder, `vkt_envs.recording.record_tasks`). The environment must record frames
    (`record_frames=True`)."""
    from vkt_envs.kuka.demos import rollout_pick_and_place
    from vkt_envs.kuka.objects import TASKS
    from vkt_envs.recording import record_tasks

    yield from record_tasks(
        env, rollout_pick_and_place, tuple(tasks) or TASKS, demos_per_task, seed, n_points, skip, seeds
    )


def evaluate_protocol(make_env, make_policy, tasks, episodes: int, start_seed: int, workers=None, max_steps=None):
    """The paper's real-robot protocol over the pairs `tasks` (none: all 18): `episodes` trials (65 in the paper),
    the pairs in turn, each on a random layout of its own; success per object as k of n, and overall."""
    from vkt_envs.kuka.trials import evaluate_trials, summarize_trials

    return summarize_trials(evaluate_trials(make_env, make_policy, episodes, start_seed, workers, tasks, max_steps))


ENVIRONMENT = Environment("kuka", make_env, make_expert, KukaConfig, evaluate_protocol, record_dataset)
