"""Each point-set loss backend on 1920 pairs of 100 points (batch 96 x T = 20, the paper's step), forward + backward.

Prints one `name: value` line per figure (seconds, best of --repeats), and the exact EMD's gap to each approximation.

    .venv/bin/python benchmarks/emd_backends.py [--pairs 1920] [--points 100] [--repeats 3]
"""

from __future__ import annotations

import argparse
import time

import torch

from vkt_model import chamfer, emd_exact, emd_pot, emd_sinkhorn


def polylines(pairs: int, points: int, generator: torch.Generator) -> torch.Tensor:
    """Chain-like sets: points evenly spaced along random 3-segment polylines in [-0.8, 0.8]^2."""
    corners = torch.rand(pairs, 4, 2, generator=generator) * 1.6 - 0.8
    s = torch.linspace(0, 3, points)
    segment = s.floor().clamp(max=2).long()
    t = (s - segment).unsqueeze(-1)
    return corners[:, segment] * (1 - t) + corners[:, segment + 1] * t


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

    backends = {
        "exact_assignment_1_thread": lambda q: emd_exact(q, target, p=1, threads=1),
        "exact_assignment_thread_pool": lambda q: emd_exact(q, target, p=1, threads=0),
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
    show("exact_vs_pot_max_abs_diff", (exact[:n] - values["pot_emd2"]).abs().max().item())
    for name in ["geomloss_sinkhorn_release_defaults", "geomloss_sinkhorn_tight"]:
        show(f"{name}_mean_rel_diff_to_exact", ((values[name][:n] - exact[:n]).abs() / exact[:n]).mean().item())
    show("mean_exact_emd", exact.mean().item())


if __name__ == "__main__":
    main()
