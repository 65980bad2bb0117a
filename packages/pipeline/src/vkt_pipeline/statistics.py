"""Summaries over seeds: mean, standard deviation and a percentile-bootstrap confidence interval of the mean."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class Summary:
    mean: float
    std: float  # sample standard deviation over runs (ddof=1; 0 for a single run)
    low: float  # bootstrap confidence interval of the mean
    high: float
    runs: int

    def latex(self, digits: int = 1, scale: float = 1.0) -> str:
        if self.runs == 0:
            return "--"
        mean, std = self.mean * scale, self.std * scale
        return f"{mean:.{digits}f}" if self.runs == 1 else f"{mean:.{digits}f} $\\pm$ {std:.{digits}f}"


def summarize(values, confidence: float = 0.95, resamples: int = 10_000, seed: int = 0) -> Summary:
    """Mean over runs with a percentile bootstrap interval (resampling runs with replacement)."""
    x = np.asarray(values, dtype=np.float64)
    if x.size == 0:
        return Summary(float("nan"), float("nan"), float("nan"), float("nan"), 0)
    if x.size == 1:
        return Summary(float(x[0]), 0.0, float(x[0]), float(x[0]), 1)
    rng = np.random.default_rng(seed)
    means = x[rng.integers(0, x.size, size=(resamples, x.size))].mean(axis=1)
    alpha = (1 - confidence) / 2
    low, high = np.quantile(means, [alpha, 1 - alpha])
    return Summary(float(x.mean()), float(x.std(ddof=1)), float(low), float(high), int(x.size))
