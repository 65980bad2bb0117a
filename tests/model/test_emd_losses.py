"""EMD backends against POT's exact solver, their invariances, masks, resampling, Chamfer and the NaN guard; the
exact backend's assignment solver against scipy's linear_sum_assignment (values, ties, sizes, gradients)."""

from __future__ import annotations

import math
import os

import numpy as np
import ot
import pytest
import torch
from scipy.optimize import linear_sum_assignment

from vkt_model import (
    LossConfig,
    action_loss,
    chain_loss,
    chamfer,
    emd_exact,
    emd_pot,
    emd_sinkhorn,
    point_set_distance,
    resample_targets,
)
from vkt_model.assignment import assign_costs, assign_points
from vkt_model.losses import optimal_assignment


def random_sets(k: int, n: int, m: int | None = None, seed: int = 0) -> tuple[torch.Tensor, torch.Tensor]:
    g = torch.Generator().manual_seed(seed)
    return torch.rand(k, n, 2, generator=g) * 2 - 1, torch.rand(k, m or n, 2, generator=g) * 2 - 1


def pot_reference(pred: torch.Tensor, target: torch.Tensor, p: int) -> np.ndarray:
    """POT's exact EMD in float64 numpy, with uniform weights: the ground truth."""
    out = []
    for q, t in zip(pred.double().numpy(), target.double().numpy(), strict=True):
        cost = ot.dist(q, t, metric="euclidean") ** p
        out.append(ot.emd2(np.full(len(q), 1 / len(q)), np.full(len(t), 1 / len(t)), cost))
    return np.array(out)


@pytest.mark.parametrize("p", [1, 2])
def test_exact_assignment_equals_pot(p):
    pred, target = random_sets(8, 12)
    ours = emd_exact(pred, target, p=p).numpy()
    np.testing.assert_allclose(ours, pot_reference(pred, target, p), rtol=1e-5, atol=1e-6)
    np.testing.assert_allclose(emd_pot(pred, target, p=p).numpy(), pot_reference(pred, target, p), rtol=1e-5)


def test_exact_assignment_matches_a_brute_force_permutation():
    import itertools

    pred, target = random_sets(1, 6, seed=3)
    cost = torch.cdist(pred[0].double(), target[0].double())
    best = min(sum(cost[i, j].item() for i, j in enumerate(perm)) for perm in itertools.permutations(range(6))) / 6
    assert emd_exact(pred, target).item() == pytest.approx(best, rel=1e-6)


@pytest.mark.parametrize("p", [1, 2])
def test_sinkhorn_approaches_exact_emd_with_small_blur_and_slow_annealing(p):
    """geomloss's defaults (blur 0.05, scaling 0.5: the release's) are a coarse approximation; tight ones converge."""
    pred, target = random_sets(4, 20, seed=1)
    exact = pot_reference(pred, target, p)
    coarse = emd_sinkhorn(pred, target, p=p).numpy()
    tight = emd_sinkhorn(pred, target, p=p, blur=0.001, scaling=0.95).numpy()
    np.testing.assert_allclose(tight, exact, rtol=0.02)
    assert np.abs(tight - exact).mean() < np.abs(coarse - exact).mean()


@pytest.mark.parametrize("backend", ["exact", "sinkhorn", "pot", "chamfer"])
def test_invariant_to_point_order(backend):
    pred, target = random_sets(3, 15, seed=2)
    visible = torch.ones(3, 15, dtype=torch.bool)
    config = LossConfig(backend=backend)
    base = point_set_distance(pred, target, visible, config)
    shuffled = point_set_distance(pred[:, torch.randperm(15)], target[:, torch.randperm(15)], visible, config)
    torch.testing.assert_close(base, shuffled, rtol=1e-5, atol=1e-6)


@pytest.mark.parametrize("backend", ["exact", "pot", "chamfer"])
def test_zero_for_identical_sets(backend):
    pred, _ = random_sets(3, 15, seed=4)
    target = pred[:, torch.randperm(15)].clone()
    value = point_set_distance(pred, target, torch.ones(3, 15, dtype=torch.bool), LossConfig(backend=backend))
    assert value.abs().max().item() < 1e-6
    assert (
        point_set_distance(pred, target + 0.1, torch.ones(3, 15, dtype=torch.bool), LossConfig(backend=backend))[0]
        > 0.05
    )


def test_debiased_sinkhorn_is_near_zero_for_identical_sets():
    pred, _ = random_sets(2, 15, seed=4)
    assert emd_sinkhorn(pred, pred.clone()).abs().max().item() < 1e-4


def test_exact_gradient_flows_through_matched_pairs():
    pred, target = random_sets(4, 10, seed=5)
    a, b = pred.clone().requires_grad_(), pred.clone().requires_grad_()
    emd_exact(a, target).sum().backward()
    emd_pot(b, target).sum().backward()
    torch.testing.assert_close(a.grad, b.grad, rtol=1e-4, atol=1e-6)
    # each predicted point is pulled towards its own matched target with a unit vector / N
    norms = a.grad.norm(dim=-1) * 10
    torch.testing.assert_close(norms, torch.ones_like(norms), rtol=1e-5, atol=1e-5)


def test_resample_targets_keeps_visible_points_in_order():
    points = torch.arange(12.0).view(1, 6, 2)
    visible = torch.tensor([[True, False, True, True, False, False]])
    out = resample_targets(points, visible, 6)
    kept = points[0, [0, 2, 3]]
    assert torch.equal(out[0], kept.repeat_interleave(2, dim=0))
    identity = resample_targets(points, torch.ones(1, 6, dtype=torch.bool), 6)
    assert torch.equal(identity, points)


def test_resampled_emd_equals_the_unequal_size_emd_when_sizes_divide():
    """M = N / 2 visible points, each repeated twice, is exactly the EMD with weights 1/M against 1/N."""
    pred, target = random_sets(5, 16, 8, seed=6)
    visible = torch.ones(5, 8, dtype=torch.bool)
    ours = point_set_distance(pred, target, visible, LossConfig(backend="exact")).numpy()
    np.testing.assert_allclose(ours, pot_reference(pred, target, 1), rtol=1e-5, atol=1e-6)


def test_invisible_points_are_ignored():
    pred, target = random_sets(2, 10, seed=7)
    garbage = torch.full((2, 5, 2), 50.0)
    padded = torch.cat([target, garbage], dim=1)
    visible = torch.cat([torch.ones(2, 10, dtype=torch.bool), torch.zeros(2, 5, dtype=torch.bool)], dim=1)
    for backend in ["exact", "sinkhorn", "chamfer"]:
        config = LossConfig(backend=backend)
        full = point_set_distance(pred, target, torch.ones(2, 10, dtype=torch.bool), config)
        torch.testing.assert_close(point_set_distance(pred, padded, visible, config), full)


def test_chamfer_known_value():
    pred = torch.tensor([[[0.0, 0.0], [1.0, 0.0]]])
    target = torch.tensor([[[0.0, 0.0], [0.0, 2.0], [9.0, 9.0]]])
    visible = torch.tensor([[True, True, False]])
    # pred -> nearest visible target: 0 and 1 (mean 0.5); target -> nearest pred: 0 and 2 (mean 1.0)
    assert chamfer(pred, target, visible).item() == pytest.approx(1.5)
    assert chamfer(pred, target, visible, p=2).item() == pytest.approx(0.5 + 2.0)


def test_chain_loss_masks_empty_targets_and_reports_per_step():
    B, V, T, N = 2, 2, 3, 8
    pred, target = random_sets(B * V * T, N, seed=8)
    pred = pred.view(B, V, T, N, 2).requires_grad_()
    target = target.view(B, V, T, N, 2)
    visible = torch.ones(B, V, T, N, dtype=torch.bool)
    visible[1, 1] = False  # a padded view
    visible[:, :, 2] = False  # a step out of view everywhere
    result = chain_loss(pred, target, visible, LossConfig())
    assert result.pairs == (B * V - 1) * 2
    assert math.isnan(result.per_step[2].item())
    per_pair = emd_exact(pred.detach().reshape(-1, N, 2), target.reshape(-1, N, 2)).view(B, V, T)
    valid = visible.any(-1)
    expected_steps = [per_pair[..., t][valid[..., t]].mean() for t in range(2)]
    torch.testing.assert_close(result.per_step[:2], torch.stack(expected_steps))
    torch.testing.assert_close(result.loss.detach(), torch.stack(expected_steps).mean())
    result.loss.backward()
    assert pred.grad[1, 1].abs().sum() == 0 and pred.grad[:, :, 2].abs().sum() == 0
    assert pred.grad[0, 0, 0].abs().sum() > 0


def test_chain_loss_with_no_visible_target_is_zero_and_differentiable():
    pred = torch.zeros(1, 1, 2, 4, 2, requires_grad=True)
    result = chain_loss(pred, torch.zeros(1, 1, 2, 4, 2), torch.zeros(1, 1, 2, 4, dtype=torch.bool), LossConfig())
    assert result.loss.item() == 0 and result.pairs == 0
    result.loss.backward()


def test_chain_loss_rejects_mismatched_shapes():
    with pytest.raises(ValueError, match="must share"):
        chain_loss(torch.zeros(1, 2, 3, 4, 2), torch.zeros(1, 2, 4, 4, 2), torch.ones(1, 2, 4, 4), LossConfig())


def test_thread_pool_gives_the_same_assignment():
    pred, target = random_sets(20, 12, seed=9)
    torch.testing.assert_close(emd_exact(pred, target, threads=1), emd_exact(pred, target, threads=3))


@pytest.mark.parametrize("backend", ["exact", "sinkhorn", "chamfer"])
def test_nan_predictions_give_a_nan_loss(backend):
    pred = torch.zeros(1, 1, 1, 4, 2, requires_grad=True)
    target = torch.rand(1, 1, 1, 4, 2)
    broken = pred * float("nan")
    loss = chain_loss(broken, target, torch.ones(1, 1, 1, 4, dtype=torch.bool), LossConfig(backend=backend)).loss
    assert torch.isnan(loss)  # the trainer then stops the run (tests/train)


def test_nan_in_a_visible_target_is_a_clear_error():
    target = torch.zeros(1, 1, 1, 4, 2)
    target[..., 0, 0] = float("nan")
    visible = torch.ones(1, 1, 1, 4, dtype=torch.bool)
    with pytest.raises(ValueError, match="NaN or infinite"):
        chain_loss(torch.zeros(1, 1, 1, 4, 2), target, visible, LossConfig())
    visible[..., 0] = False  # a NaN where the point is invisible is ignored
    for backend in ["exact", "sinkhorn", "chamfer"]:
        loss = chain_loss(torch.zeros(1, 1, 1, 4, 2), target, visible, LossConfig(backend=backend)).loss
        assert torch.isfinite(loss), backend


def test_action_loss_ignores_padded_dimensions():
    pred = torch.tensor([[[1.0, 2.0, 99.0]]])
    actions = torch.tensor([[[0.0, 0.0, 0.0]]])
    mask = torch.tensor([[True, True, False]])
    assert action_loss(pred, actions, mask).item() == pytest.approx(1.5)


# --- the exact solver (vkt_model.assignment) against scipy's linear_sum_assignment ---------------------------------


def chain_sets(k: int, n: int, noise: float = 0.1, seed: int = 0) -> tuple[torch.Tensor, torch.Tensor]:
    """Predictions = targets + noise, the targets evenly spaced along random 3-segment polylines (as the benchmark)."""
    g = torch.Generator().manual_seed(seed)
    corners = torch.rand(k, 4, 2, generator=g) * 1.6 - 0.8
    s = torch.linspace(0, 3, n)
    segment = s.floor().clamp(max=2).long()
    t = (s - segment).unsqueeze(-1)
    target = corners[:, segment] * (1 - t) + corners[:, segment + 1] * t
    return (target + noise * torch.randn(target.shape, generator=g)).clamp(-1, 1), target


def distances(a: torch.Tensor, b: torch.Tensor) -> torch.Tensor:
    """Pairwise Euclidean distances, computed directly (cdist's matmul shortcut loses digits)."""
    return torch.cdist(a, b, compute_mode="donot_use_mm_for_euclid_dist")


def scipy_emd(pred: torch.Tensor, target: torch.Tensor, p: int) -> np.ndarray:
    """The mean matched cost of scipy's optimal assignment on the float64 cdist costs: the reference values."""
    cost = (distances(pred.double(), target.double()) ** p).numpy()
    return np.array([c[np.arange(len(c)), linear_sum_assignment(c)[1]].mean() for c in cost])


def assert_permutations(match: np.ndarray) -> None:
    assert match.dtype == np.int64
    assert (np.sort(match, axis=-1) == np.arange(match.shape[-1])).all()


def assert_equals_scipy(pred: torch.Tensor, target: torch.Tensor, p: int) -> None:
    """The solver's assignment is a permutation of the same cost as scipy's (float64), and emd_exact agrees."""
    match = assign_points(pred.double().numpy(), target.double().numpy(), p)
    assert_permutations(match)
    cost = (distances(pred.double(), target.double()) ** p).numpy()
    ours = np.take_along_axis(cost, match[..., None], -1)[..., 0].mean(-1)
    reference = scipy_emd(pred, target, p)
    np.testing.assert_allclose(ours, reference, rtol=0, atol=1e-9 * max(1.0, float(np.abs(reference).max())))
    np.testing.assert_allclose(emd_exact(pred.double(), target.double(), p=p).numpy(), reference, rtol=0, atol=1e-6)
    np.testing.assert_allclose(emd_exact(pred, target, p=p).numpy(), reference, rtol=1e-6, atol=1e-6)  # float32


@pytest.mark.parametrize("p", [1, 2, 3])
@pytest.mark.parametrize("n", [1, 2, 3, 5, 16, 50, 100])
def test_exact_solver_equals_scipy_on_uniform_sets(n, p):
    pred, target = random_sets(12, n, seed=n)
    assert_equals_scipy(pred, target, p)


@pytest.mark.parametrize("p", [1, 2])
def test_exact_solver_equals_scipy_on_chain_like_sets(p):
    pred, target = chain_sets(48, 100, seed=p)
    assert_equals_scipy(pred, target, p)
    assert_equals_scipy(*chain_sets(16, 100, noise=0.01, seed=3), p)  # near-identity matchings
    assert_equals_scipy(*chain_sets(16, 100, noise=0.5, seed=4), p)


def test_exact_solver_equals_scipy_on_large_sets():
    pred, target = random_sets(2, 300, seed=11)
    assert_equals_scipy(pred, target, 1)
    assert_equals_scipy(*chain_sets(2, 300, seed=12), 1)


@pytest.mark.parametrize("p", [1, 2])
def test_exact_solver_with_ties(p):
    g = torch.Generator().manual_seed(13)
    base = torch.rand(6, 10, 2, generator=g)
    doubled = base.repeat_interleave(2, dim=1)  # every point twice, in both sets
    assert_equals_scipy(doubled, doubled[:, torch.randperm(20, generator=g)], p)
    assert_equals_scipy(torch.rand(6, 20, 2, generator=g), doubled, p)  # duplicates on one side only
    grid = torch.randint(0, 3, (6, 30, 2), generator=g).float()  # integer points: many equal costs
    assert_equals_scipy(grid, torch.randint(0, 3, (6, 30, 2), generator=g).float(), p)
    same = torch.full((3, 25, 2), 0.25)  # all points equal: every assignment is optimal
    assert_equals_scipy(same, same.clone(), p)
    assert_equals_scipy(same, torch.rand(3, 25, 2, generator=g), p)
    assert emd_exact(same, same.clone(), p=p).abs().max().item() == 0


def test_exact_solver_sizes_one_two_and_no_pairs():
    a, b = torch.tensor([[[0.0, 0.0]]]), torch.tensor([[[3.0, 4.0]]])
    assert emd_exact(a, b).tolist() == [5.0]
    assert emd_exact(a, b, p=2).tolist() == [25.0]
    pred = torch.tensor([[[0.0, 0.0], [1.0, 0.0]], [[0.0, 0.0], [1.0, 0.0]]])
    target = torch.tensor([[[1.1, 0.0], [0.1, 0.0]], [[0.0, 1.0], [1.0, 1.0]]])
    torch.testing.assert_close(emd_exact(pred, target), torch.tensor([0.1, 1.0]))
    assert assign_points(pred.numpy(), target.numpy()).tolist() == [[1, 0], [0, 1]]
    empty = torch.zeros(0, 7, 2, requires_grad=True)
    value = emd_exact(empty, torch.zeros(0, 7, 2))
    assert value.shape == (0,)
    value.sum().backward()
    assert assign_costs(np.zeros((0, 4, 4))).shape == (0, 4)
    assert optimal_assignment(np.zeros((3, 0, 0))).shape == (3, 0)


@pytest.mark.parametrize("p", [1, 2])
def test_exact_gradient_equals_the_scipy_matched_gradient(p):
    """Continuous random sets have a unique optimum: the same matching, so the same gradient."""
    for pred, target in [random_sets(10, 40, seed=14), chain_sets(10, 60, seed=15)]:
        cost = (distances(pred.double(), target.double()) ** p).numpy()
        match = torch.from_numpy(np.stack([linear_sum_assignment(c)[1] for c in cost]))
        a, b = pred.clone().requires_grad_(), pred.clone().requires_grad_()
        emd_exact(a, target, p=p).sum().backward()
        matched = target.gather(1, match.unsqueeze(-1).expand_as(target))
        (b - matched).norm(dim=-1).pow(p).mean(-1).sum().backward()
        torch.testing.assert_close(a.grad, b.grad, rtol=1e-5, atol=1e-7)


def test_exact_solver_on_cost_matrices_equals_scipy():
    """optimal_assignment on any real costs: negative ones, integer ties, rectangular-free (K, N, N)."""
    rng = np.random.default_rng(16)
    for cost in [rng.normal(size=(20, 30, 30)), rng.integers(-3, 4, size=(20, 30, 30)).astype(float)]:
        match = optimal_assignment(cost)
        assert_permutations(match)
        ours = np.take_along_axis(cost, match[..., None], -1)[..., 0].sum(-1)
        reference = [c[np.arange(30), linear_sum_assignment(c)[1]].sum() for c in cost]
        np.testing.assert_allclose(ours, reference, rtol=0, atol=1e-9)
    huge = rng.random((4, 12, 12)) * 1e305  # prices of costs this large would overflow: they are scaled first
    match = assign_costs(huge)
    ours = np.take_along_axis(huge, match[..., None], -1)[..., 0].sum(-1)
    reference = [c[np.arange(12), linear_sum_assignment(c)[1]].sum() for c in huge]
    np.testing.assert_allclose(ours, reference, rtol=1e-12)
    with pytest.raises(ValueError, match="must be"):
        assign_costs(np.zeros((2, 3, 4)))


def test_exact_solver_threads_give_the_same_assignment():
    pred, target = chain_sets(64, 60, seed=17)  # large enough for the thread pool
    points = pred.double().numpy(), target.double().numpy()
    single = assign_points(*points, 1, threads=1)
    assert (assign_points(*points, 1, threads=2) == single).all()
    assert (assign_points(*points, 1, threads=0) == single).all()
    cost = (distances(pred.double(), target.double())).numpy()
    assert (assign_costs(cost, threads=3) == assign_costs(cost, threads=1)).all()


def test_exact_solver_threads_default_to_the_allocated_cpus(monkeypatch):
    from vkt_model import assignment

    monkeypatch.setattr(os, "cpu_count", lambda: 64)
    monkeypatch.setattr(os, "sched_getaffinity", lambda pid: {0, 1, 2}, raising=False)
    pools = []
    real = assignment._thread_pool
    monkeypatch.setattr(assignment, "_thread_pool", lambda threads: pools.append(threads) or real(threads))
    pred, target = chain_sets(64, 60, seed=17)  # large enough for the thread pool
    points = pred.double().numpy(), target.double().numpy()
    assert (assign_points(*points, 1, threads=0) == assign_points(*points, 1, threads=1)).all()
    assert pools == [3]


def test_exact_solver_non_finite_pairs_get_a_value_of_nan_and_leave_the_others_exact():
    pred, target = random_sets(4, 9, seed=18)
    pred[1, 3, 0] = float("nan")
    pred[2, 0, 1] = float("inf")
    values = emd_exact(pred, target)
    assert torch.isnan(values[1]) and not torch.isfinite(values[2])
    keep = [0, 3]
    np.testing.assert_allclose(values[keep].numpy(), scipy_emd(pred[keep], target[keep], 1), atol=1e-6)
    match = assign_points(pred.double().numpy(), target.double().numpy())
    assert_permutations(match)
    assert (match[1] == np.arange(9)).all() and (match[2] == np.arange(9)).all()  # any assignment: the identity
    cost = distances(pred.double(), target.double()).numpy()
    assert (optimal_assignment(cost)[1] == np.arange(9)).all()
    far = torch.full((1, 9, 2), 1e200, dtype=torch.float64)  # finite points whose squared distances overflow
    assert_permutations(assign_points(far.numpy(), -far.numpy(), 2))
    wide = pred[[0, 3]].double() * 1e140  # costs near 1e280: scaled down inside, the same optimum
    match = assign_points(wide.numpy(), target[[0, 3]].double().numpy() * 1e140, 2)
    cost = (distances(wide, target[[0, 3]].double() * 1e140) ** 2).numpy()
    ours = np.take_along_axis(cost, match[..., None], -1)[..., 0].sum(-1)
    np.testing.assert_allclose(ours, [c[np.arange(9), linear_sum_assignment(c)[1]].sum() for c in cost], rtol=1e-12)
