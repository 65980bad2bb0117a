"""Seeds of demonstrations, of held-out validation demonstrations and of evaluations, from three disjoint ranges,
so that no policy is evaluated on a layout it was shown, and no held-out error is measured on one it trained on.

Demonstrations reset only with seeds in DEMONSTRATION: the one recorder (`recording.record_tasks`, which Calvin's
play and Kuka's macro actions use too) takes the seeds of its demonstration of index i from `episode_seed`, ATTEMPTS
of them, disjoint from every other index's. Evaluations use seeds in EVALUATION: the pipeline's `evaluate` stage
passes every run's through `evaluation_seed` (and params refuse an `eval_start_seed` outside it), Calvin's
evaluation sequences draw their scene seeds from it, and the default start seed of every evaluator and of `vkt
rollout` lies in it. Held-out demonstrations (`prepare`'s validation split, on which nothing trains) use seeds in
VALIDATION: the recorders take the range to draw from (`seeds`) and derive the same offsets from its start. A
checked seed outside its range is a ValueError, so no profile value can make two of them meet.
"""

from __future__ import annotations

import operator
from typing import TYPE_CHECKING

if TYPE_CHECKING:  # importing this module stays instant (the command line reads its ranges)
    import numpy as np

DEMONSTRATION = range(0, 2**30)
EVALUATION = range(2**30, 2**31)  # ends below 2**32, which NumPy's legacy RandomState (gym-aloha's cube) needs
VALIDATION = range(2**31, 2**32)  # held-out demonstrations; below 2**32 as well
KINDS = {DEMONSTRATION: "demonstration", EVALUATION: "evaluation", VALIDATION: "validation"}


ATTEMPTS = 10  # seeds a demonstration tries, in turn, before the recorder gives up


def episode_seed(seed: int, index: int, attempt: int, seeds: range = DEMONSTRATION) -> int:
    """The seed of attempt `attempt` (< ATTEMPTS) at the demonstration of index `index` from `seed`: ATTEMPTS
    seeds per index, from the start of `seeds` (DEMONSTRATION, or VALIDATION for held-out demonstrations), checked
    to lie in it."""
    if not 0 <= attempt < ATTEMPTS or index < 0:
        raise ValueError(f"episode_seed: index must be >= 0 and attempt in [0, {ATTEMPTS}), got {index}, {attempt}")
    return checked(seeds.start + seed + ATTEMPTS * index + attempt, seeds)


def evaluation_seed(seed: int) -> int:
    """`seed`, checked to lie in EVALUATION."""
    return _check(seed, EVALUATION, "evaluation")


def checked(seed: int, seeds: range) -> int:
    """`seed`, checked to lie in `seeds` (DEMONSTRATION, VALIDATION or EVALUATION)."""
    return _check(seed, seeds, KINDS[seeds])


def draw(rng: np.random.Generator, seeds: range) -> int:
    """A seed drawn uniformly from `seeds` (DEMONSTRATION or EVALUATION)."""
    return int(rng.integers(seeds.start, seeds.stop))


def _check(seed: int, seeds: range, kind: str) -> int:
    seed = operator.index(seed)  # an integer (NumPy's too), never a float
    if not seeds.start <= seed < seeds.stop:
        raise ValueError(
            f"{kind} seed {seed} is outside [{seeds.start}, {seeds.stop}): demonstrations use seeds in "
            f"[{DEMONSTRATION.start}, {DEMONSTRATION.stop}), evaluations seeds in [{EVALUATION.start}, "
            f"{EVALUATION.stop}), held-out validation demonstrations seeds in [{VALIDATION.start}, "
            f"{VALIDATION.stop}), so that no evaluation repeats a demonstration's layout"
        )
    return seed
