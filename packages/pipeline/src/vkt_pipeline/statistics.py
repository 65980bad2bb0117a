"""Summaries over training seeds and evaluation episodes: the mean, the standard deviation over evaluation repeats
(what the paper reports), and a hierarchical percentile-bootstrap confidence interval that carries both the
training and the evaluation variance.

A cell's values come grouped by training seed (one policy trained again from another seed), each group holding
that policy's evaluation samples: its episodes (a success of 0 or 1, a Calvin sequence's length) where the records
give them, else its repeats' values. The bootstrap resamples training seeds with replacement, then each chosen seed's
samples with replacement, and takes the mean of the seed means; the point estimate is the mean of the seed means
(each seed weighs the same). Episodes, not repeats, are the second level: three repeats of a few episodes each would
give the interval three values to draw from. With one training seed this is the plain bootstrap over episodes,
and it says nothing of training variance: `Summary.seeds` tells the tables to say so. `difference` bootstraps the
gap between two cells the same way, each resampled on its own, so a comparison's interval that excludes zero is
one the training and evaluation noise would rarely produce.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass

import numpy as np

CONFIDENCE, RESAMPLES = 0.95, 10_000


@dataclass(frozen=True)
class Summary:
    mean: float  # mean of the training seeds' means
    std: float  # sample standard deviation over every repeat (ddof=1; 0 for a single repeat)
    low: float  # hierarchical bootstrap confidence interval of the mean
    high: float
    repeats: int  # evaluation repeats, all seeds together
    seeds: int = 1  # training seeds

    def latex(self, digits: int = 1, scale: float = 1.0) -> str:
        return "--" if self.repeats == 0 else self.text(digits, scale, " $\\pm$ ")

    def text(self, digits: int = 1, scale: float = 1.0, plus_minus: str = " ± ") -> str:
        """The mean, with the standard deviation where there are several repeats (one repeat has no spread)."""
        mean = f"{self.mean * scale:.{digits}f}"
        return mean if self.repeats == 1 else f"{mean}{plus_minus}{self.std * scale:.{digits}f}"


Groups = Mapping[object, Sequence[float]]  # training seed -> its evaluation samples (episodes, or repeats)


def _groups(values: Sequence[float] | Groups) -> list[np.ndarray]:
    """Non-empty groups of values: a plain sequence is one training seed."""
    raw = values.values() if isinstance(values, Mapping) else [values]
    return [g for g in (np.asarray(v, dtype=np.float64) for v in raw) if g.size]


def _resampled_means(groups: list[np.ndarray], rng: np.random.Generator, resamples: int) -> np.ndarray:
    """`resamples` bootstrap means of the seed means: seeds drawn with replacement, then each one's samples."""
    chosen = rng.integers(0, len(groups), size=(resamples, len(groups)))
    seed_means = np.empty(chosen.shape)
    for s, g in enumerate(groups):  # every draw of seed s: a resample of its repeats
        where = chosen == s
        seed_means[where] = g[rng.integers(0, g.size, size=(int(where.sum()), g.size))].mean(axis=1)
    return seed_means.mean(axis=1)


def summarize(values: Sequence[float] | Groups, episodes: Groups | None = None, confidence: float = CONFIDENCE,
              resamples: int = RESAMPLES, seed: int = 0) -> Summary:  # fmt: skip
    """`values`: the repeats' values (a plain sequence: one seed's) give the std and the counts; the mean and the
    hierarchical bootstrap interval come from `episodes` (training seed -> its episodes' values) where given,
    else from the repeats."""
    by_seed = _groups(values)
    pooled = np.concatenate(by_seed) if by_seed else np.empty(0)
    if pooled.size == 0:
        return Summary(float("nan"), float("nan"), float("nan"), float("nan"), 0, 0)
    std = float(pooled.std(ddof=1)) if pooled.size > 1 else 0.0
    groups = _groups(episodes) if episodes else by_seed
    mean = float(np.mean([g.mean() for g in groups]))
    if sum(g.size for g in groups) == 1:
        return Summary(mean, std, mean, mean, 1, 1)
    means = _resampled_means(groups, np.random.default_rng(seed), resamples)
    alpha = (1 - confidence) / 2
    low, high = np.quantile(means, [alpha, 1 - alpha])
    return Summary(mean, std, float(low), float(high), int(pooled.size), len(by_seed))


@dataclass(frozen=True)
class Difference:
    """a - b: the gap between two cells' means, with its hierarchical bootstrap interval."""

    mean: float
    low: float
    high: float

    @property
    def excludes_zero(self) -> bool:
        return self.low > 0 or self.high < 0


def difference(a: Sequence[float] | Groups, b: Sequence[float] | Groups, confidence: float = CONFIDENCE,
               resamples: int = RESAMPLES, seed: int = 0) -> Difference | None:  # fmt: skip
    """The gap between the means of `a` and `b`, each resampled on its own; None when either has no value."""
    first, second = _groups(a), _groups(b)
    if not first or not second:
        return None
    rng = np.random.default_rng(seed)
    gaps = _resampled_means(first, rng, resamples) - _resampled_means(second, rng, resamples)
    alpha = (1 - confidence) / 2
    low, high = np.quantile(gaps, [alpha, 1 - alpha])
    mean = float(np.mean([g.mean() for g in first]) - np.mean([g.mean() for g in second]))
    return Difference(mean, float(low), float(high))
