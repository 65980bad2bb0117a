"""Calvin's long-horizon evaluation: each sequence of 5 subtasks runs from its initial state without resets, 360
steps per subtask at most, and stops at its first failure.

Reported, as Calvin does: the success rate at each sequence step k (the share of sequences whose first k subtasks all
succeeded), the average length (mean number of consecutive successes = the sum of those 5 rates) and the
success of each task over the times it was attempted. The paper's protocol is 3 runs x 1000 sequences.

Sequences run in spawned worker processes that build their environment and policy once (the machinery of
`vkt_envs.evaluation`); the policy factory receives the environment, so the scripted expert evaluates like any
learned policy. Before each subtask the policy is reset with that subtask's instruction: always a held-out
phrasing (`tasks.evaluation_instruction`), never one of the training annotations play data is labelled with,
as Calvin evaluates with phrasings of its own; each result records the instructions given.
"""

from __future__ import annotations

import logging
from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np

from vkt_core.interfaces import Env, Policy
from vkt_envs.calvin.sequences import SEQUENCE_LENGTH, EvaluationSequence, check_sequence
from vkt_envs.calvin.tasks import evaluation_instruction
from vkt_envs.evaluation import run_in_workers

log = logging.getLogger(__name__)


@dataclass(frozen=True)
class SequenceResult:
    index: int
    seed: int
    tasks: tuple[str, ...]
    successes: tuple[bool, ...]  # one per subtask attempted; a sequence stops after its first False
    steps: tuple[int, ...]
    instructions: tuple[str, ...] = ()  # the held-out phrasing each attempted subtask was given

    @property
    def length(self) -> int:
        """Consecutive successes from the start."""
        count = 0
        for success in self.successes:
            if not success:
                break
            count += 1
        return count


def run_sequence(
    env, policy: Policy, sequence: EvaluationSequence, index: int = 0, max_steps: int | None = None
) -> SequenceResult:
    """One sequence: reset to its initial state, then each subtask until success, its step limit, or failure."""
    limit = max_steps or env.max_steps
    successes, steps, instructions = [], [], []
    for k, task in enumerate(sequence.tasks):
        instruction = evaluation_instruction(task, sequence.seed + k)
        observation = env.reset(sequence.seed, task, instruction) if k == 0 else env.begin(task, instruction)
        instructions.append(observation.instruction)
        policy.reset(observation.instruction)
        success, count, done = False, 0, False
        while not done and count < limit:
            for action in np.atleast_2d(policy.act(observation)):
                result = env.step(action)
                count += 1
                observation, success, done = result.observation, result.success, result.done
                if done or count >= limit:
                    break
        successes.append(bool(success))
        steps.append(count)
        if not success:
            break
    return SequenceResult(index, sequence.seed, sequence.tasks, tuple(successes), tuple(steps), tuple(instructions))


def evaluate_sequences(
    make_env: Callable[[], Env],
    make_policy: Callable[[Env], Policy],
    sequences: Sequence[EvaluationSequence],
    workers: int | None = None,
    max_steps: int | None = None,
    description: str = "calvin sequences",
) -> list[SequenceResult]:
    """Every sequence, over worker processes (default: one per usable CPU); results in sequence order. Each
    sequence is checked first: an infeasible one raises a ValueError naming its first infeasible task before
    anything runs."""
    if not sequences:
        raise ValueError("calvin: evaluate_sequences needs at least one sequence")
    for sequence in sequences:
        check_sequence(sequence)
    jobs = [(sequence, i, max_steps) for i, sequence in enumerate(sequences)]
    return run_in_workers(make_env, make_policy, run_sequence, jobs, workers, description)


def summarize(results: Sequence[SequenceResult], length: int = SEQUENCE_LENGTH) -> dict:
    """Success rate at each sequence step, average length, and per-task successes / attempts."""
    if not results:
        raise ValueError("calvin: no sequence results to summarize")
    lengths = np.array([r.length for r in results])
    rates = [float(np.mean(lengths >= k)) for k in range(1, length + 1)]
    per_task: dict[str, dict[str, float]] = {}
    for r in results:
        for task, success in zip(r.tasks, r.successes, strict=False):
            entry = per_task.setdefault(task, {"successes": 0, "attempts": 0})
            entry["attempts"] += 1
            entry["successes"] += int(success)
    for entry in per_task.values():
        entry["rate"] = entry["successes"] / entry["attempts"]
    return {
        "sequences": len(results),
        "success_rates": rates,
        "average_length": float(lengths.mean()),
        "per_task": dict(sorted(per_task.items())),
    }
