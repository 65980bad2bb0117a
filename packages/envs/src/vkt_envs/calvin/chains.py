"""Calvin's long-horizon chains: five subtasks in a row, each feasible from the state the previous ones leave.

`sample_chains(n, seed=0)` is deterministic: one generator drives both the scene seed of each chain's initial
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

CHAIN_LENGTH = 5  # Calvin's


@dataclass(frozen=True)
class Chain:
    seed: int  # scene seed of the initial state (`layout.initial_state(seed)`)
    tasks: tuple[str, ...]

    def __post_init__(self) -> None:
        unknown = [t for t in self.tasks if t not in TASKS]
        if unknown:
            raise ValueError(
                f"calvin: unknown tasks {unknown} in chain {list(self.tasks)}; expected some of {list(TASK_NAMES)}"
            )
        if not self.tasks:
            raise ValueError("calvin: a chain needs at least one task")


def check_chain(chain: Chain) -> list[Symbolic]:
    """The symbolic states before each task and after the last, or a ValueError naming the first task that is
    infeasible where it stands, and why."""
    state = from_initial(layout.initial_state(chain.seed))
    states = [state]
    for k, name in enumerate(chain.tasks):
        reason = infeasible(TASKS[name], state)
        if reason is not None:
            raise ValueError(
                f"calvin: chain {list(chain.tasks)} from scene seed {chain.seed} is infeasible: "
                f"task {k + 1} {name!r} cannot be done because {reason}"
            )
        state = effect(TASKS[name], state)
        states.append(state)
    return states


def sample_chain(rng: np.random.Generator, state: Symbolic, length: int, tries: int = 100) -> tuple[str, ...] | None:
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


def sample_chains(count: int, seed: int = 0, length: int = CHAIN_LENGTH) -> list[Chain]:
    """`count` chains of `length` feasible tasks, the same ones for the same `seed` (Calvin samples with 0)."""
    if count < 1:
        raise ValueError(f"calvin: the number of chains must be at least 1, got {count}")
    if length < 1:
        raise ValueError(f"calvin: the chain length must be at least 1, got {length}")
    rng = np.random.default_rng(seed)
    chains = []
    while len(chains) < count:
        scene_seed = draw(rng, EVALUATION)
        tasks = sample_chain(rng, from_initial(layout.initial_state(scene_seed)), length)
        if tasks is not None:
            chains.append(Chain(scene_seed, tasks))
    return chains
