"""Each point-set loss backend on 1920 pairs of 100 points (batch 96 x T = 20, the paper's step), forward + backward.

Prints one `name: value` line per figure (seconds, best of --repeats), and the exact EMD's gap to each approximation.
The exact backend (vkt_model.assignment's solver) is also timed against the solver it replaced, scipy's
linear_sum_assignment pair by pair on the cdist costs (`_scipy_exact`, one thread and a thread pool over the same
cores), on the chain-like sets and on uniform random sets, with the largest difference in value.

    .venv/bin/python benchmarks/emd_backends.py [--pairs 1920] [--points 100] [--repeats 3]
"""

from __future__ import annotations

import argparse
import functools
import time
from concurrent.futures import ThreadPoolExecutor

import numpy as np
import torch

from vkt_data import usable_cpus
from vkt_model import chamfer, emd_exact, emd_pot, emd_sinkhorn


def polylines(pairs: int, points: int, generator: torch.Generator) -> torch.Tensor:
    """Chain-like sets: points evenly spaced along random 3-segment polylines in [-0.8, 0.8]^2."""
    corners = torch.rand(pairs, 4, 2, generator=generator) * 1.6 - 0.8
    s = torch.linspace(0, 3, points)
    segment = s.floor().clamp(max=2).long()
    t = (s - segment).unsqueeze(-1)
    return corners[:, segment] * (1 - t) + corners[:, segment + 1] * t


@functools.lru_cache(maxsize=4)
def _scipy_pool(threads: int) -> ThreadPoolExecutor:
    return ThreadPoolExecutor(max_workers=threads, thread_name_prefix="scipy-emd")


def _scipy_exact(pred: torch.Tensor, target: torch.Tensor, p: int = 1, threads: int = 0) -> torch.Tensor:
    """The reference: emd_exact as it was, scipy's linear_sum_assignment on each pair's cdist costs (the pairs split
    over a thread pool), the gradient through the matched pairs."""
    from scipy.optimize import linear_sum_assignment

    cost = torch.cdist(pred.detach().double(), target.detach().double(), compute_mode="donot_use_mm_for_euclid_dist")
    cost = (cost**p).numpy()  # (K, N, N)
    cost[~np.isfinite(cost).all((1, 2))] = 0

    def solve(chunk: np.ndarray) -> np.ndarray:
        return np.stack([linear_sum_assignment(c)[1] for c in chunk]) if len(chunk) else np.zeros((0, cost.shape[2]))

    threads = threads or usable_cpus()
    if threads == 1 or len(cost) < 2 * threads:
        match = solve(cost)
    else:
        match = np.concatenate(list(_scipy_pool(threads).map(solve, np.array_split(cost, threads))))
    match = torch.from_numpy(match.astype(np.int64))
    matched = target.gather(1, match.unsqueeze(-1).expand_as(target))
    return (pred - matched).norm(dim=-1).pow(p).mean(-1)


def show(name: str, value: float | int) -> None:
    print(f"{name}: {value:.4g}" if isinstance(value, float) else f"{name}: {value}", flush=True)


def timed(fn, pred: torch.Tensor, repeats: int) -> tuple[float, torch.Tensor]:
    best, value = float("inf"), None
    for _ in range(repeats):
        leaf = pred.clone().requires_grad_()
        start = time.perf_counter()
        value = fn(leaf)
        value.sum().backward()
        best = min(best, time.perf_counter() - start)
    return best, value.detach()


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--pairs", type=int, default=1920)
    parser.add_argument("--points", type=int, default=100)
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--subset", type=int, default=192, help="pairs for POT and tight Sinkhorn (slow), scaled up")
    args = parser.parse_args()
    g = torch.Generator().manual_seed(0)
    target = polylines(args.pairs, args.points, g)
    pred = (target + 0.1 * torch.randn(target.shape, generator=g)).clamp(-1, 1)
    visible = torch.ones(args.pairs, args.points, dtype=torch.bool)
    n = min(args.subset, args.pairs)
    start = time.perf_counter()
    emd_exact(pred[:2], target[:2])
    show("exact_first_call_seconds", time.perf_counter() - start)  # loads the compiled solver (compiles it if new)

    backends = {
        "exact_assignment_1_thread": lambda q: emd_exact(q, target, p=1, threads=1),
        "exact_assignment_thread_pool": lambda q: emd_exact(q, target, p=1, threads=0),
        "scipy_assignment_1_thread": lambda q: _scipy_exact(q, target, p=1, threads=1),
        "scipy_assignment_thread_pool": lambda q: _scipy_exact(q, target, p=1, threads=0),
        "geomloss_sinkhorn_release_defaults": lambda q: emd_sinkhorn(q, target, p=1),
        "geomloss_sinkhorn_p2_release_defaults": lambda q: emd_sinkhorn(q, target, p=2),
        "chamfer": lambda q: chamfer(q, target, visible, p=1),
    }
    values, seconds = {}, {}
    for name, fn in backends.items():
        seconds[name], values[name] = timed(fn, pred, args.repeats)
        show(f"{name}_seconds", seconds[name])
    # POT loops in Python and tight Sinkhorn (blur 0.001, scaling 0.95: ~150 annealing steps) is slow: on a subset,
    # timed once and scaled to all pairs
    subset = {
        "pot_emd2": lambda q: emd_pot(q[:n], target[:n], p=1),
        "geomloss_sinkhorn_tight": lambda q: emd_sinkhorn(q[:n], target[:n], p=1, blur=0.001, scaling=0.95),
    }
    show("subset_pairs", n)
    for name, fn in subset.items():
        seconds[name], values[name] = timed(fn, pred, 1)
        show(f"{name}_seconds", seconds[name] * args.pairs / n)
    show("exact_thread_pool_speedup", seconds["exact_assignment_1_thread"] / seconds["exact_assignment_thread_pool"])
    exact = values["exact_assignment_1_thread"]
    # the exact solver on all cores against scipy pair by pair on the same cores (the criterion: thread pool)
    fast = seconds["exact_assignment_thread_pool"]
    show("exact_speedup_vs_scipy_1_thread", seconds["scipy_assignment_1_thread"] / fast)
    show("exact_speedup_vs_scipy_thread_pool", seconds["scipy_assignment_thread_pool"] / fast)
    show("exact_speedup_vs_scipy_per_pair", seconds["scipy_assignment_thread_pool"] / fast)
    show(
        "exact_1_thread_speedup_vs_scipy_1_thread",
        seconds["scipy_assignment_1_thread"] / seconds["exact_assignment_1_thread"],
    )
    show("exact_vs_scipy_max_abs_diff", (exact - values["scipy_assignment_1_thread"]).abs().max().item())
    # a second case: uniform random sets in [-1, 1]^2, no chain structure
    uniform_target = torch.rand(target.shape, generator=g) * 2 - 1
    uniform_pred = torch.rand(target.shape, generator=g) * 2 - 1
    uniform = {
        "exact": lambda q: emd_exact(q, uniform_target, p=1, threads=0),
        "scipy": lambda q: _scipy_exact(q, uniform_target, p=1, threads=0),
    }
    for name, fn in uniform.items():
        seconds[f"uniform_{name}"], values[f"uniform_{name}"] = timed(fn, uniform_pred, args.repeats)
        show(f"uniform_{name}_assignment_thread_pool_seconds", seconds[f"uniform_{name}"])
    show("uniform_exact_speedup_vs_scipy_thread_pool", seconds["uniform_scipy"] / seconds["uniform_exact"])
    show("uniform_exact_vs_scipy_max_abs_diff", (values["uniform_exact"] - values["uniform_scipy"]).abs().max().item())
    show("exact_vs_pot_max_abs_diff", (exact[:n] - values["pot_emd2"]).abs().max().item())
    for name in ["geomloss_sinkhorn_release_defaults", "geomloss_sinkhorn_tight"]:
        show(f"{name}_mean_rel_diff_to_exact", ((values[name][:n] - exact[:n]).abs() / exact[:n]).mean().item())
    show("mean_exact_emd", exact.mean().item())


if __name__ == "__main__":
    main()
