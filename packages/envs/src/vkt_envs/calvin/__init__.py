"""The Calvin-protocol tabletop (PyBullet, Franka Panda): a stand-in for Calvin D, which is PyBullet + Panda.

The Panda from pybullet_data stands at the origin before a desk with a drawer, a sliding door, a button that
toggles a green LED, a lever switch that lights a bulb, and three blocks (red, blue, pink); one static camera,
200 x 200 by default. 27 tasks over Calvin's families (see `tasks`), each with three training annotations and a
held-out phrasing that only evaluation uses; a task oracle that compares the state at the start of a subtask with
the current one; scripted IK experts for every task from any feasible state; play-like demonstrations; Calvin's
5-task sequences and their evaluator.

    from vkt_envs.calvin import make_env, make_expert
    from vkt_envs.calvin.sequences import sample_sequences
    from vkt_envs.calvin.sequence_eval import evaluate_sequences, summarize
    from vkt_envs.registry import EnvFactory
    env = make_env(width=200, height=200)            # CalvinConfig fields
    observation = env.reset(seed=0, task="open_drawer")
    sequences = sample_sequences(1000, seed=0)        # deterministic, feasible from their initial states
    results = evaluate_sequences(EnvFactory("calvin"), make_expert, sequences)  # summarize(results)["average_length"]

modules: layout (the desk as data and URDF), scene (the PyBullet world), tasks (names, annotations), oracle
(start vs current state), symbolic (preconditions and effects), env (the Env), planner (the scripted IK experts'
plans), expert (the policy that replays them), sequences (the deterministic sampler), sequence_eval (Calvin's
evaluator), play (play data).

Measured with the scripted expert (2-core shared CPU; render=False, which changes nothing but the images):
every task 20/20 from seeds 100-119 (540/540; 44-164 steps, mean 83, of the 360 allowed); 100 sequences sampled
with seed 0 (scene seeds drawn from the evaluation range): success 1, 1, 1, 0.99, 0.99 at the five sequence steps,
average length 4.98 (sequence 8's rotate_blue_block_left times out after a push). With 200 x 200 rendering one
worker runs about 63 steps/s (the "visual" Panda meshes are 8x slower to render).
"""

from __future__ import annotations

from typing import Any

from vkt_core.configs import config_from_mapping
from vkt_core.evaluation import AVERAGE_LENGTH, EvaluationRecord
from vkt_envs.calvin.config import CalvinConfig
from vkt_envs.registry import Environment
from vkt_envs.seeds import DEMONSTRATION

__all__ = ["ENVIRONMENT", "CalvinConfig", "evaluate_protocol", "make_env", "make_expert", "record_dataset"]


def make_env(**options: Any):
    """A `CalvinEnv`; `options` are `CalvinConfig` fields (width, height, render, task, ...)."""
    from vkt_envs.calvin.env import CalvinEnv

    return CalvinEnv(config_from_mapping(CalvinConfig, options, "calvin options"))


def make_expert(env):
    """The scripted expert of `env`'s current subtask (it plans when it first acts after `reset`)."""
    from vkt_envs.calvin.expert import CalvinExpert

    return CalvinExpert(env)


PLAY = ("play",)  # Calvin's demonstrations: play, one recorded task (its ENVIRONMENT's recorded_tasks)


def record_dataset(
    env, tasks=PLAY, demos_per_task: int = 10, seed: int = 0, n_points: int = 100, skip: int = 0, seeds=DEMONSTRATION
):
    """(index, episode) for `demos_per_task` play episodes of each of `tasks` (PLAY: Calvin's data is play, not
    per-task demos), from seeds of `seeds`: the one recorder
    (`vkt_envs.recording.record_tasks`) with play's rollout."""
    from vkt_envs.calvin.play import rollout_play
    from vkt_envs.recording import record_tasks

    yield from record_tasks(env, rollout_play, tasks, demos_per_task, seed, n_points, skip, seeds)


def evaluate_protocol(make_env, make_policy, tasks, episodes: int, start_seed: int, workers=None, max_steps=None):
    """Calvin's protocol: `episodes` 5-task sequences sampled with seed `start_seed`, a sequence stops at its first
        failure; success rate at each sequence step, average length, per-task success, and every sequence (its scene
    seed, tasks, successes and completed length)."""
    from vkt_envs.calvin.sequence_eval import evaluate_sequences, summarize
    from vkt_envs.calvin.sequences import sample_sequences

    results = evaluate_sequences(make_env, make_policy, sample_sequences(episodes, seed=start_seed), workers, max_steps)
    summary = summarize(results)
    per_task = {task: entry["rate"] for task, entry in summary["per_task"].items()}
    sequences = tuple(
        {"seed": r.seed, "tasks": list(r.tasks), "successes": list(r.successes), "length": r.length} for r in results
    )
    return EvaluationRecord(AVERAGE_LENGTH, summary["average_length"], per_task,
                            success_at_length=summary["success_rates"], episodes=sequences)  # fmt: skip


ENVIRONMENT = Environment(
    "calvin", make_env, make_expert, CalvinConfig, evaluate_protocol, record_dataset, recorded_tasks=PLAY
)
