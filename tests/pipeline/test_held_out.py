"""The held-out errors' arithmetic (vkt_pipeline.held_out, stages.aggregate): the chain EMD in pixels of the
model's input, the evenly spaced steps, and the rows an episode's errors become."""

from __future__ import annotations

import math
from types import SimpleNamespace

import numpy as np
import pytest
import torch

from vkt_pipeline import held_out
from vkt_pipeline.held_out import HeldOutSamples, chain_emd, held_out_steps
from vkt_pipeline.latex import render
from vkt_pipeline.metrics import ACTION_L1, CHAIN_EMD, chain_emd_step
from vkt_pipeline.offline import held_out_table
from vkt_pipeline.results_csv import Results
from vkt_pipeline.stages.aggregate import COLUMNS, _write_csv, held_out_rows
from vkt_pipeline.summary import held_out_comparisons

SIZE = 48  # pixels of the model's input


def chains(k: int = 3, n: int = 32) -> torch.Tensor:
    return torch.rand(k, n, 2, generator=torch.Generator().manual_seed(0)) * 1.6 - 0.8  # normalised, in the image


def test_a_forecast_equal_to_the_truth_has_emd_zero():
    truth = chains()
    visible = torch.ones(truth.shape[:2], dtype=torch.bool)
    assert torch.equal(chain_emd(truth.clone(), truth, visible, SIZE), torch.zeros(3, dtype=torch.float64))
    shuffled = truth[:, torch.randperm(truth.shape[1])]  # a set: the order of its points does not matter
    assert torch.allclose(chain_emd(shuffled, truth, visible, SIZE), torch.zeros(3, dtype=torch.float64))


def test_a_shifted_forecast_has_the_shift_as_its_emd_in_input_pixels():
    truth = chains()
    visible = torch.ones(truth.shape[:2], dtype=torch.bool)
    shift_pixels = torch.tensor([3.0, 4.0])  # 5 pixels of the 48 x 48 input
    shifted = truth + shift_pixels * 2 / SIZE  # normalised units: 2 / SIZE a pixel
    assert torch.allclose(chain_emd(shifted, truth, visible, SIZE), torch.full((3,), 5.0, dtype=torch.float64))
    # 5 pixels of a 96-pixel input is 2.5 of a 48-pixel one: the unit is the model input's pixel
    assert torch.allclose(chain_emd(shifted, truth, visible, 2 * SIZE), torch.full((3,), 10.0, dtype=torch.float64))


def test_a_chain_no_view_sees_has_no_emd():
    truth = chains(k=2)
    visible = torch.ones(truth.shape[:2], dtype=torch.bool)
    visible[1] = False
    emd = chain_emd(truth + 2 / SIZE * torch.tensor([1.0, 0.0]), truth, visible, SIZE)
    assert math.isclose(float(emd[0]), 1.0, rel_tol=1e-6) and math.isnan(float(emd[1]))


def test_a_forecast_step_no_view_saw_is_null_in_the_episode_row_not_nan(monkeypatch):
    """The held-out record must be JSON (write_record refuses NaN): a step of an episode whose chain no view saw
    was not measured, and says so as None (null), which aggregate leaves out."""
    target = chains(k=2 * 1 * 2).view(2, 1, 2, 32, 2)  # (B, V, T, M, 2): two samples of one episode, one view
    visible = torch.ones(2, 1, 2, 32, dtype=torch.bool)
    visible[:, :, 1] = False  # forecast step 1: no true point visible in any sample
    batch = SimpleNamespace(chains=target, chain_visible=visible, view_mask=torch.ones(2, 1, dtype=torch.bool))
    monkeypatch.setattr(held_out, "collate", lambda items: batch)
    samples = SimpleNamespace(draw=lambda i, seed: i, index=np.array([[0, 0], [0, 5]]),
                              store=SimpleNamespace(attributes=lambda e: {"task": "push"}))  # fmt: skip
    found = HeldOutSamples(samples, [0, 1], norm=None).errors(lambda b: (None, b.chains), SIZE)
    assert found == [{"episode": 0, "task": "push", "chain_emd": [pytest.approx(0.0, abs=1e-6), None]}]


def test_held_out_steps_are_evenly_spaced_and_distinct():
    assert held_out_steps(101, 5).tolist() == [0, 25, 50, 75, 100]
    assert held_out_steps(3, 16).tolist() == [0, 1, 2]  # a short episode: every step once


def test_each_held_out_episode_becomes_a_row_and_each_replicate_its_means():
    record = {
        "replicates": [
            {"train_seed": 0, "episodes": [
                {"episode": 0, "task": "push", "action_l1": 0.5, "chain_emd": [1.0, 3.0]},
                {"episode": 1, "task": "reach", "action_l1": 1.5, "chain_emd": [None, 5.0]},  # null: unseen
            ]},
            {"train_seed": 1, "episodes": [{"episode": 0, "task": "push", "action_l1": 0.25}]},
        ]
    }  # fmt: skip
    rows, episodes = held_out_rows(record, {"policy": "p", "env": "metaworld"})
    value = {(r["train_seed"], r["metric"], r["task"]): r["value"] for r in rows}
    assert value[(0, ACTION_L1, "")] == pytest.approx(1.0) and value[(0, ACTION_L1, "reach")] == 1.5
    assert value[(0, CHAIN_EMD, "")] == pytest.approx((2.0 + 5.0) / 2)  # each episode's mean over its steps
    assert value[(0, chain_emd_step(0), "")] == 1.0  # the step no view saw is left out, not counted as 0
    assert value[(1, ACTION_L1, "")] == 0.25 and (1, CHAIN_EMD, "") not in value  # the image-free: no chains
    assert {r["repeat"] for r in rows if r["train_seed"] == 1} == {1}
    per_episode = [(e["train_seed"], e["task"], e["value"]) for e in episodes if e["metric"] == ACTION_L1]
    assert per_episode == [(0, "push", 0.5), (0, "reach", 1.5), (1, "push", 0.25)]
    assert np.isfinite([e["value"] for e in episodes]).all()


def policy_columns(method: str, env: str = "metaworld") -> dict:
    columns = dict.fromkeys(COLUMNS, "")
    return columns | {"policy": f"{method}-{env}", "method": method, "variant": method, "agent": "specialized",
                      "chain": "full", "loss": "exact", "data_fraction": 1.0, "env": env}  # fmt: skip


def write_results(tmp_path, records: dict[str, dict]) -> Results:
    rows, episodes = [], []
    for method, record in records.items():
        found = held_out_rows(record, policy_columns(method))
        rows += found[0]
        episodes += found[1]
    _write_csv(tmp_path / "results.csv", rows)
    _write_csv(tmp_path / "episodes.csv", episodes)
    return Results(tmp_path / "results.csv")


def replicate(seed: int, l1: list[float], emd: list[float] | None = None) -> dict:
    episodes = [{"episode": e, "task": "push", "action_l1": v} for e, v in enumerate(l1)]
    for episode, value in zip(episodes, emd or [], strict=False):
        episode["chain_emd"] = [value, value]
    return {"train_seed": seed, "episodes": episodes}


def test_the_offline_companion_pools_seeds_and_compares_on_held_out_error(tmp_path):
    results = write_results(tmp_path, {
        "vkt": {"replicates": [replicate(0, [0.2, 0.4], [2.0, 4.0]), replicate(1, [0.4, 0.6], [3.0, 5.0])]},
        "bct": {"replicates": [replicate(0, [0.9, 1.1, 1.0])]},
    })  # fmt: skip
    tex = render(held_out_table(results, "table_a2"))  # Meta-World only: single view (not run), multi view (VKT)
    multi = next(line for line in tex.splitlines() if line.startswith("multi view"))
    assert multi == "multi view & 0.400 $\\pm$ 0.141 & 3.500 $\\pm$ 0.707 \\\\"  # the mean over seeds +- their std
    assert "single view & -- & --" in tex
    table_1 = render(held_out_table(results, "table1"))
    assert "specialized & BCT & -- & -- & 1.000$^\\dagger$ & --" in table_1  # one seed, no chains
    comparisons = "\n".join(held_out_comparisons(results))
    (row,) = [r for r in comparisons.splitlines() if r.startswith("| VKT vs BCT (specialized) | rlbench")]
    cells = row.split(" | ")
    assert cells[2:4] == ["action L1", "-0.600"] and cells[5] == "VKT" and cells[6] == "yes |"
    assert "chain EMD" not in row and "| VKT vs BCT (specialized) | rlbench (metaworld) | chain EMD" not in comparisons


def test_a_comparison_with_one_held_out_episode_on_a_side_says_it_cannot_tell(tmp_path):
    results = write_results(tmp_path, {
        "vkt": {"replicates": [replicate(0, [0.2, 0.4])]},
        "bct": {"replicates": [replicate(0, [0.9])]},  # one episode of one seed: an interval without spread
    })  # fmt: skip
    (row,) = [r for r in held_out_comparisons(results) if r.startswith("| VKT vs BCT (specialized) | rlbench")]
    assert row.endswith("| VKT | too few episodes |")
