"""CALVIN's long-horizon evaluation of a policy in the real CALVIN: each evaluation sequence starts from its
initial condition, its five subtasks run one after another without a reset, each given its validation phrasing,
judged by calvin_env's task oracle after every action and stopped after 360 actions; a sequence ends at its first
failure. Its length is the number of subtasks solved in a row; the record holds the success rate at chain lengths
1..5 and the average length (`vkt_envs.calvin.sequence_eval.summarize`, CALVIN's `count_success` and mean).

Sequences are the jobs of `vkt_envs.evaluation.run_in_workers`, so an evaluation stopped midway resumes after its
finished sequences (the evaluate stage's journal).
"""

from __future__ import annotations

import numpy as np

from vkt_core.evaluation import AVERAGE_LENGTH, EvaluationRecord
from vkt_envs.calvin.sequence_eval import SequenceResult, summarize
from vkt_envs.calvin_d.sequences import evaluation_sequences
from vkt_envs.evaluation import run_in_workers


def run_sequence(env, policy, index: int, condition: dict, tasks: tuple[str, ...], max_steps: int | None = None):
    """One evaluation sequence (`SequenceResult.seed` holds its index among CALVIN's sequences)."""
    limit = max_steps or env.max_steps
    successes, steps, instructions = [], [], []
    for k, task in enumerate(tasks):
        observation = env.reset(0, task, condition) if k == 0 else env.begin(task)
        instructions.append(observation.instruction)
        policy.reset(observation.instruction)
        success, count = False, 0
        while not success and count < limit:
            for action in np.atleast_2d(policy.act(observation)):
                result = env.step(action)
                count += 1
                observation, success = result.observation, result.success
                if success or count >= limit:
                    break
        successes.append(success)
        steps.append(count)
        if not success:
            break
    return SequenceResult(index, index, tuple(tasks), tuple(successes), tuple(steps), tuple(instructions))


def evaluate_sequences(make_env, make_policy, count: int, workers=None, max_steps=None) -> list[SequenceResult]:
    """The first `count` of CALVIN's generator's sequences for `count` (all 1000: CALVIN's evaluation)."""
    jobs = [(i, condition, tasks, max_steps) for i, (condition, tasks) in enumerate(evaluation_sequences(count))]
    return run_in_workers(make_env, make_policy, run_sequence, jobs, workers, "calvin_d sequences")


def sequence_record(results: list[SequenceResult], conditions: list[dict]) -> EvaluationRecord:
    """The evaluate stage's record: the average length (its value), the success rate at chain lengths 1..5,
    per-task rates, and every sequence (its initial condition, tasks, successes, steps, length)."""
    summary = summarize(results)
    return EvaluationRecord(
        AVERAGE_LENGTH,
        summary["average_length"],
        per_task={task: entry["rate"] for task, entry in summary["per_task"].items()},
        success_at_length=summary["success_rates"],
        details={"sequences_from": "CALVIN's evaluation generator (get_sequences)"},
        episodes=tuple(
            {
                "index": r.index,
                "condition": conditions[r.index],
                "tasks": list(r.tasks),
                "successes": list(r.successes),
                "steps": list(r.steps),
                "instructions": list(r.instructions),
                "length": r.length,
            }
            for r in results
        ),
    )
