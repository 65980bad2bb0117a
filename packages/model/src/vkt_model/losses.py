"""Point-set losses between predicted chains Q (N points) and rendered chains P (M points, some invisible).

EMD(P, Q) = sum_ij gamma*_ij C_ij with C_ij = ||p_i - q_j||^p and gamma* the optimal transport plan (paper, Eq. 1).
Every backend returns the same quantity, the optimal plan's *mean* cost per point (uniform weights 1/N), so numbers
are comparable across backends and across N (the paper's sum is N times this):
- "exact": the optimal one-to-one assignment, by vkt_model.assignment's solver (Jonker-Volgenant shortest augmenting
  paths, compiled with numba, the costs computed pair by pair inside it, the pairs split over a thread pool; the
  same optimum as scipy's linear_sum_assignment, several times faster); the gradient flows through the matched
  pairs. Exact for equal-size sets; the CPU default.
- "sinkhorn": geomloss's Sinkhorn divergence (the paper's and the release's solver; blur, scaling, debias from config).
- "pot": POT's exact network-simplex `emd2`, one pair at a time; for validation metrics and tests.
- "chamfer": the ablation: mean distance from each predicted point to its nearest visible target point plus the
  mean from each visible target point to its nearest prediction (not density-aware).
Targets with M != N points, or with invisible points, are resampled to N points first (the EMD backends compare
equal-size sets); a (sample, view, step) whose target has no visible point is left out of the loss.

The losses compute in float32 (float64 stays float64) whatever autocast context their caller holds: `chain_loss` and
`action_loss` turn autocast off and cast bf16/fp16 inputs up (`in_float32`). Under bf16 autocast geomloss's Sinkhorn
iterations would otherwise run in bf16, its loss 20% off float32's and its gradient at cosine 0.8 to float32's.
"""

from __future__ import annotations

import contextlib
import functools
import math
from dataclasses import dataclass

import numpy as np
import torch

from vkt_model.config import LossConfig


@dataclass(frozen=True)
class ChainLoss:
    loss: torch.Tensor  # scalar, differentiable: the mean over steps of each step's mean over its valid pairs
    per_step: torch.Tensor  # (T,) detached, for logging; NaN for a step with no visible target at all
    pairs: int  # (sample, view, step) triples with a non-empty target


def in_float32(loss):
    """`loss` run with autocast off on its tensors' devices and its half-precision tensor arguments cast to float32.

    The gradient flows back through the cast in the inputs' own dtype.
    """

    @functools.wraps(loss)
    def full_precision(*args, **kwargs):
        tensors = [x for x in (*args, *kwargs.values()) if isinstance(x, torch.Tensor)]
        with contextlib.ExitStack() as stack:
            for device_type in sorted({x.device.type for x in tensors}):
                stack.enter_context(torch.autocast(device_type, enabled=False))
            args = tuple(_upcast(x) for x in args)
            return loss(*args, **{name: _upcast(x) for name, x in kwargs.items()})

    return full_precision


def _upcast(x):
    is_half = isinstance(x, torch.Tensor) and x.is_floating_point() and x.element_size() < 4
    return x.float() if is_half else x


def resample_targets(points: torch.Tensor, visible: torch.Tensor, n: int) -> torch.Tensor:
    """The visible points of each set, in their order, resampled to n: (K, M, 2), (K, M) -> (K, n, 2).

    Output point j is visible point floor((j + 1/2) m / n) of the m visible ones: the identity when m = n, each point
    repeated n/m times when m divides n, an even subsample when m > n. Every set must have a visible point.
    """
    m = visible.sum(-1, keepdim=True)  # (K, 1)
    order = torch.argsort((~visible).to(torch.uint8), dim=-1, stable=True)  # (K, M): visible first, in order
    j = torch.arange(n, device=points.device, dtype=torch.float64) + 0.5
    pick = torch.minimum((j * m / n).floor().long(), (m - 1).clamp_min(0))  # (K, n)
    index = order.gather(-1, pick)  # (K, n)
    return points.gather(1, index.unsqueeze(-1).expand(-1, -1, points.shape[-1]))


def optimal_assignment(cost: np.ndarray, threads: int = 0) -> np.ndarray:
    """cost (K, N, N) -> for each pair, the column matched to each row (K, N), an optimal assignment.

    The exact solver of vkt_model.assignment, the pairs split over `threads` workers (0: one per CPU this process
    may use); a pair with a non-finite cost gets the identity.
    """
    from vkt_model.assignment import assign_costs

    return assign_costs(cost, threads)


def emd_exact(pred: torch.Tensor, target: torch.Tensor, p: int = 1, threads: int = 0) -> torch.Tensor:
    """EMD of equal-size sets by the optimal assignment: (K, N, 2), (K, N, 2) -> (K,), differentiable in both."""
    from vkt_model.assignment import assign_points

    points = [x.detach().cpu().numpy() for x in (pred, target)]  # to float64 inside, by numpy
    # the costs ||q_i - t_j||^p are computed inside the solver; a pair with a NaN prediction gets any assignment
    # (the identity) and its loss stays NaN for check_finite
    match = torch.from_numpy(assign_points(*points, p, threads)).to(pred.device)  # (K, N)
    matched = target.gather(1, match.unsqueeze(-1).expand_as(target))  # (K, N, 2): the target matched to each point
    distance = (pred - matched).norm(dim=-1)
    return (distance if p == 1 else distance.pow(p)).mean(-1)


def emd_sinkhorn(
    pred: torch.Tensor, target: torch.Tensor, p: int = 1, blur: float = 0.05, scaling: float = 0.5, debias: bool = True
) -> torch.Tensor:
    """geomloss's Sinkhorn divergence between uniform sets: (K, N, 2), (K, M, 2) -> (K,)."""
    from geomloss import SamplesLoss

    # an upper bound on the sets' diameter, from finite values only (geomloss's own estimate fails on a NaN)
    extent = torch.nan_to_num(torch.cat([pred.detach(), target.detach()], dim=1), 0.0, 0.0, 0.0).abs().amax()
    diameter = max(2 * math.sqrt(2) * float(extent), 1e-3)
    loss = SamplesLoss(
        "sinkhorn", p=p, blur=blur, scaling=scaling, debias=debias, diameter=diameter, backend="tensorized"
    )
    value = loss(pred, target)  # (K,)
    return value * 2 if p == 2 else value  # geomloss's p=2 cost is ||x - y||^2 / 2


def emd_pot(pred: torch.Tensor, target: torch.Tensor, p: int = 1) -> torch.Tensor:
    """POT's exact EMD (network simplex), pair by pair, differentiable through POT's torch backend -> (K,)."""
    import ot

    values = []
    for q, t in zip(pred.double(), target.double(), strict=True):
        cost = torch.cdist(q, t, compute_mode="donot_use_mm_for_euclid_dist") ** p  # (N, M)
        a = q.new_full((len(q),), 1 / len(q))
        b = t.new_full((len(t),), 1 / len(t))
        values.append(ot.emd2(a, b, cost))
    return torch.stack(values).to(pred.dtype) if values else pred.new_zeros(0)


def chamfer(pred: torch.Tensor, target: torch.Tensor, visible: torch.Tensor, p: int = 1) -> torch.Tensor:
    """Chamfer distance with invisible target points ignored: (K, N, 2), (K, M, 2), (K, M) -> (K,)."""
    d = torch.cdist(pred, target, compute_mode="donot_use_mm_for_euclid_dist").pow(p)  # (K, N, M)
    to_target = d.masked_fill(~visible.unsqueeze(1), math.inf).amin(-1).mean(-1)  # (K,)
    to_pred = torch.where(visible, d.amin(1), 0.0)  # (K, M); an invisible point may hold anything, even NaN
    from_target = to_pred.sum(-1) / visible.sum(-1).clamp_min(1)  # (K,)
    return to_target + from_target


def point_set_distance(
    pred: torch.Tensor, target: torch.Tensor, visible: torch.Tensor, config: LossConfig
) -> torch.Tensor:
    """The configured distance between each predicted set (K, N, 2) and its target (K, M, 2) with a visible point."""
    if config.backend == "chamfer":
        return chamfer(pred, target, visible, config.p)
    if target.shape[1] != pred.shape[1] or not bool(visible.all()):
        target = resample_targets(target, visible, pred.shape[1])  # (K, N, 2)
    if config.backend == "exact":
        return emd_exact(pred, target, config.p, config.threads)
    if config.backend == "sinkhorn":
        return emd_sinkhorn(
            pred, target, config.p, config.sinkhorn_blur, config.sinkhorn_scaling, config.sinkhorn_debias
        )
    return emd_pot(pred, target, config.p)


@in_float32
def chain_loss(pred: torch.Tensor, target: torch.Tensor, visible: torch.Tensor, config: LossConfig) -> ChainLoss:
    """Predicted chains (B, V, T, N, 2) against Batch.chains (B, V, T, M, 2) with Batch.chain_visible (B, V, T, M).

    Padded views and steps whose chain is out of view have no visible point and are left out; the loss is the mean
    over steps of each step's mean over its valid (sample, view) pairs, as the release averages per step over T.
    """
    B, V, T, N, _ = pred.shape
    if target.shape[:3] != (B, V, T) or visible.shape != target.shape[:4]:
        raise ValueError(
            f"chains: predictions {tuple(pred.shape)}, targets {tuple(target.shape)} and visibility "
            f"{tuple(visible.shape)} must share (B, V, T) = {(B, V, T)}"
        )
    visible = visible.bool()
    if not bool(torch.isfinite(target[visible]).all()):
        raise ValueError("chains: the target has NaN or infinite coordinates at points marked visible")
    flat_pred, flat_target = pred.reshape(-1, N, 2), target.reshape(B * V * T, -1, 2)
    flat_visible = visible.reshape(B * V * T, -1)
    valid = flat_visible.any(-1)  # (K,)
    rows = valid.nonzero()[:, 0]
    values = point_set_distance(flat_pred[rows], flat_target[rows], flat_visible[rows], config)  # (K_valid,)
    per_pair = pred.new_zeros(B * V * T).index_put((rows,), values).view(B * V, T)
    counts = valid.view(B * V, T).sum(0)  # (T,)
    per_step = per_pair.sum(0) / counts.clamp_min(1)  # (T,)
    has = counts > 0
    loss = per_step[has].mean() if bool(has.any()) else pred.sum() * 0.0
    report = torch.where(has, per_step.detach(), torch.full_like(per_step, math.nan))
    return ChainLoss(loss=loss, per_step=report, pairs=len(rows))


@in_float32
def action_loss(pred: torch.Tensor, actions: torch.Tensor, action_mask: torch.Tensor) -> torch.Tensor:
    """BCT's behaviour-cloning loss: L1 over the action dimensions each sample's environment has. (B, T, A) -> ()."""
    mask = action_mask.unsqueeze(1).to(pred.dtype)  # (B, 1, A)
    return ((pred - actions).abs() * mask).sum() / (mask.sum() * pred.shape[1]).clamp_min(1)
