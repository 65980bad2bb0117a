"""Seeds of demonstrations and of evaluations, from two disjoint ranges, so that no policy is evaluated on a
layout it was shown.

Demonstrations reset only with seeds in DEMONSTRATION: every recorder (`recording.record` and `record_tasks`,
Kuka's `record_demos`) passes each seed it derives from its `seed` through `demonstration_seed`, and Calvin's play
draws its scene seeds from the range. Evaluations use seeds in EVALUATION: the pipeline's `evaluate` stage passes
every run's through `evaluation_seed` (and params refuse an `eval_start_seed` outside it), Calvin's evaluation
sequences draw their scene seeds from it, and the default start seed of every evaluator and of `vkt eval` lies in
it. A checked seed outside its range is a ValueError, so no profile value can make the two meet.
"""

from __future__ import annotations

import operator
from typing import TYPE_CHECKING

if TYPE_CHECKING:  # importing this module stays instant (the command line reads its ranges)
    import numpy as np

DEMONSTRATION = range(0, 2**30)
EVALUATION = range(2**30, 2**31)  # ends below 2**32, which NumPy's legacy RandomState (gym-aloha's cube) needs


def demonstration_seed(seed: int) -> int:
    """`seed`, checked to lie in DEMONSTRATION."""
    return _check(seed, DEMONSTRATION, "demonstration")


def evaluation_seed(seed: int) -> int:
    """`seed`, checked to lie in EVALUATION."""
    return _check(seed, EVALUATION, "evaluation")


def draw(rng: np.random.Generator, seeds: range) -> int:
    """A seed drawn uniformly from `seeds` (DEMONSTRATION or EVALUATION)."""
    return int(rng.integers(seeds.start, seeds.stop))


def _check(seed: int, seeds: range, kind: str) -> int:
    seed = operator.index(seed)  # an integer (NumPy's too), never a float
    if not seeds.start <= seed < seeds.stop:
        raise ValueError(
            f"{kind} seed {seed} is outside [{seeds.start}, {seeds.stop}): demonstrations use seeds in "
            f"[{DEMONSTRATION.start}, {DEMONSTRATION.stop}), evaluations seeds in [{EVALUATION.start}, "
            f"{EVALUATION.stop}), so that no evaluation repeats a demonstration's layout"
        )
    return seed
