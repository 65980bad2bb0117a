"""Calvin's long-horizon sequences: five subtasks in a row, each feasible from the state the previous ones leave.

`sample_sequences(n, seed=0)` is deterministic: one generator drives both the scene seed of each sequence's initial
state (an evaluation seed, `vkt_envs.seeds`: play data never starts there) and its tasks. The next task is drawn
family first (uniformly among the families with a feasible task), then task, so that the many block tasks do not
crowd out the drawer, slider, LED and bulb. The sampler plans over the symbolic state (`tasks.Symbolic`) of the
seeded initial state, without a simulator.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from vkt_envs.calvin import layout
from vkt_envs.calvin.symbolic import Symbolic, effect, from_initial, infeasible
from vkt_envs.calvin.tasks import TASK_NAMES, TASKS
from vkt_envs.seeds import EVALUATION, draw

SEQUENCE_LENGTH = 5  # Calvin's


@dataclass(frozen=True)
class EvaluationSequence:
    seed: int  # scene seed of the initial state (`layout.initial_state(seed)`)
    tasks: tuple[str, ...]

    def __post_init__(self) -> None:
        unknown = [t for t in self.tasks if t not in TASKS]
        if unknown:
            raise ValueError(
                f"calvin: unknown tasks {unknown} in sequence {list(self.tasks)}; expected some of {list(TASK_NAMES)}"
            )
        if not self.tasks:
            raise ValueError("calvin: a sequence needs at least one task")


def check_sequence(sequence: EvaluationSequence) -> list[Symbolic]:
    """The symbolic states before each task and after the last, or a ValueError naming the first task that is
    infeasible where it stands, and why."""
    state = from_initial(layout.initial_state(sequence.seed))
    states = [state]
    for k, name in enumerate(sequence.tasks):
        reason = infeasible(TASKS[name], state)
        if reason is not None:
            raise ValueError(
                f"calvin: sequence {list(sequence.tasks)} from scene seed {sequence.seed} is infeasible: "
                f"task {k + 1} {name!r} cannot be done because {reason}"
            )
        state = effect(TASKS[name], state)
        states.append(state)
    return states


def sample_sequence(rng: np.random.Generator, state: Symbolic, length: int, tries: int = 100) -> tuple[str, ...] | None:
    """A random feasible sequence of `length` tasks from `state`, or None when `tries` random walks dead-end."""
    for _ in range(tries):
        current, chosen = state, []
        while len(chosen) < length:
            feasible: dict[str, list[str]] = {}
            for name in TASK_NAMES:
                if infeasible(TASKS[name], current) is None:
                    feasible.setdefault(TASKS[name].family, []).append(name)
            if not feasible:
                break
            family = sorted(feasible)[rng.integers(len(feasible))]
            name = feasible[family][rng.integers(len(feasible[family]))]
            chosen.append(name)
            current = effect(TASKS[name], current)
        if len(chosen) == length:
            return tuple(chosen)
    return None


def sample_sequences(count: int, seed: int = 0, length: int = SEQUENCE_LENGTH) -> list[EvaluationSequence]:
    """`count` sequences of `length` feasible tasks, the same ones for the same `seed` (Calvin samples with 0)."""
    if count < 1:
        raise ValueError(f"calvin: the number of sequences must be at least 1, got {count}")
    if length < 1:
        raise ValueError(f"calvin: the sequence length must be at least 1, got {length}")
    rng = np.random.default_rng(seed)
    sequences = []
    while len(sequences) < count:
        scene_seed = draw(rng, EVALUATION)
        tasks = sample_sequence(rng, from_initial(layout.initial_state(scene_seed)), length)
        if tasks is not None:
            sequences.append(EvaluationSequence(scene_seed, tasks))
    return sequences
