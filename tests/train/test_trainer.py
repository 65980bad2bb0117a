"""The trainer: warmup-cosine schedule, resume equivalence after a kill, two-process DDP, NaN losses."""

from __future__ import annotations

import json
import math
import os
from dataclasses import replace

import pytest
import torch
import torch.multiprocessing as mp

from helpers.regression import CONFIG, Pairs, Regression, collate, mse, network
from vkt_train import NonFiniteLoss, TrainConfig, latest_checkpoint, load_weights, train, warmup_cosine


def test_warmup_then_cosine_to_the_floor():
    config = TrainConfig(steps=110, lr=1e-3, min_lr=1e-5, warmup_steps=10)
    factor = warmup_cosine(config)
    assert factor(0) == pytest.approx(0.1) and factor(9) == pytest.approx(1.0)
    assert factor(60) == pytest.approx(0.01 + 0.99 * 0.5)  # half-way through the cosine
    assert factor(110) == pytest.approx(0.01) and factor(500) == pytest.approx(0.01)


def test_training_reduces_the_loss_and_logs_metrics(tmp_path):
    config = replace(CONFIG, steps=100, log_every=20)
    result = train(network(), mse, [Regression()], [1.0], config, tmp_path / "run", collate)
    rows = json.loads((tmp_path / "run" / "metrics.json").read_text())
    assert [r["step"] for r in rows] == [20, 40, 60, 80, 100]
    assert rows[-1]["loss"] < 0.2 * rows[0]["loss"]
    assert result.steps == 100 and result.checkpoint.name == "step_000100"


def test_held_out_errors_at_checkpoints_join_the_metrics_and_leave_training_as_it_was(tmp_path):
    """`validate` runs at every checkpoint in eval mode; though it draws from torch's RNG (as dropout would), the
    weights are those of a run without it, and a killed run resumed with it too."""
    held_out = Regression(n=32, seed=7)
    seen_modes = []

    def validate(model):
        seen_modes.append(model.training)
        torch.rand(100)  # a draw that must not move the run's RNG
        return {"held_out": torch.nn.functional.l1_loss(model(held_out.x), held_out.y)}

    plain = network()
    train(plain, mse, [Regression()], [1.0], CONFIG, tmp_path / "plain", collate)
    curve = network()
    train(curve, mse, [Regression()], [1.0], CONFIG, tmp_path / "curve", collate, stop_after=17, validate=validate)
    train(network(seed=3), mse, [Regression()], [1.0], CONFIG, tmp_path / "curve", collate, validate=validate)
    resumed = network(seed=4)
    load_weights(resumed, latest_checkpoint(tmp_path / "curve"))
    for p, q in zip(plain.state_dict().values(), resumed.state_dict().values(), strict=True):
        assert torch.equal(p, q)
    rows = json.loads((tmp_path / "curve" / "metrics.json").read_text())
    assert [r["step"] for r in rows if "held_out" in r] == [10, 20, 30]  # the checkpoints, in the logged rows
    assert all("loss" in r for r in rows) and seen_modes == [False, False, False]
    assert all(isinstance(r["held_out"], float) for r in rows if "held_out" in r)


def test_what_a_step_did_not_measure_is_left_out_of_the_row_and_null_where_nothing_measured_it(tmp_path):
    """A chain step no target of a batch showed logs NaN (vkt_model.losses): the row's mean is over the steps that
    measured it, and null in metrics.json (valid JSON, which DVC's plots read) where none did; so is a held-out
    error `validate` could not measure (None)."""
    calls = []

    def logged(model, batch: Pairs):
        loss, _ = mse(model, batch)
        calls.append(None)
        seen = 2.0 if len(calls) % 2 else math.nan  # measured on every other step only
        return loss, {"chain_step_0": torch.tensor(seen), "chain_step_1": torch.tensor(math.nan)}

    config = replace(CONFIG, steps=10, log_every=5)
    train(network(), logged, [Regression()], [1.0], config, tmp_path / "run", collate, validate=lambda m: {"emd": None})
    text = (tmp_path / "run" / "metrics.json").read_text()
    assert "NaN" not in text
    rows = json.loads(text)
    assert [(r["chain_step_0"], r["chain_step_1"]) for r in rows] == [(2.0, None), (2.0, None)]
    assert "emd" not in rows[0] and rows[1]["emd"] is None  # validated at the checkpoint, step 10


def test_a_killed_run_resumes_to_the_same_weights(tmp_path):
    uninterrupted = network()
    train(uninterrupted, mse, [Regression()], [1.0], CONFIG, tmp_path / "a", collate)
    killed = network()
    train(killed, mse, [Regression()], [1.0], CONFIG, tmp_path / "b", collate, stop_after=17)  # dies at step 17
    assert latest_checkpoint(tmp_path / "b").name == "step_000010"  # the last whole checkpoint
    resumed = network(seed=123)  # a fresh process: other initial weights, other RNG state
    torch.manual_seed(999)
    result = train(resumed, mse, [Regression()], [1.0], CONFIG, tmp_path / "b", collate)
    assert result.steps == 30
    for p, q in zip(uninterrupted.state_dict().values(), resumed.state_dict().values(), strict=True):
        assert torch.equal(p, q)
    restored = network(seed=5)
    load_weights(restored, latest_checkpoint(tmp_path / "b"))
    assert all(
        torch.equal(p, q) for p, q in zip(restored.state_dict().values(), resumed.state_dict().values(), strict=True)
    )


def test_a_fresh_run_s_draws_follow_its_seed_not_the_rng_state_before_it(tmp_path):
    """Dropout draws from torch's RNG: two fits of the same initial weights and seed agree bit for bit, whatever
    the code before them drew (as a control runs its stages in one process), and another seed draws otherwise."""
    weights = {}
    for name, drawn_before, seed in (("a", 0, 0), ("b", 1000, 0), ("c", 0, 1)):
        model = network()
        torch.randn(drawn_before)  # what an earlier stage in the process consumed
        train(model, mse, [Regression()], [1.0], replace(CONFIG, seed=seed), tmp_path / name, collate)
        weights[name] = list(model.state_dict().values())
    assert all(torch.equal(p, q) for p, q in zip(weights["a"], weights["b"], strict=True))
    assert not all(torch.equal(p, q) for p, q in zip(weights["a"], weights["c"], strict=True))


def test_nan_loss_stops_with_a_clear_error(tmp_path):
    def poisoned(model, batch):
        loss, logs = mse(model, batch)
        return loss * float("nan"), logs

    with pytest.raises(NonFiniteLoss, match="the training loss became nan at step 0"):
        train(network(), poisoned, [Regression()], [1.0], CONFIG, tmp_path / "run", collate)


def _ddp_worker(rank: int, folder: str, port: int) -> None:
    os.environ.update(
        RANK=str(rank), WORLD_SIZE="2", LOCAL_RANK=str(rank), MASTER_ADDR="127.0.0.1", MASTER_PORT=str(port)
    )
    torch.set_num_threads(1)
    config = TrainConfig(steps=3, batch_size=16, lr=1e-2, warmup_steps=0, checkpoint_every=3, grad_clip=None)
    model = torch.nn.Sequential(torch.nn.Linear(8, 16), torch.nn.Tanh(), torch.nn.Linear(16, 2))
    torch.manual_seed(0)
    for p in model.parameters():
        torch.nn.init.normal_(p, std=0.3)
    train(model, mse, [Regression()], [1.0], config, f"{folder}/ddp", collate)
    torch.distributed.destroy_process_group()


def test_two_process_ddp_makes_the_same_updates_as_one_process(tmp_path):
    port = 29500 + os.getpid() % 1000
    mp.start_processes(_ddp_worker, args=(str(tmp_path), port), nprocs=2, start_method="spawn")
    config = TrainConfig(steps=3, batch_size=16, lr=1e-2, warmup_steps=0, checkpoint_every=3, grad_clip=None)
    single = torch.nn.Sequential(torch.nn.Linear(8, 16), torch.nn.Tanh(), torch.nn.Linear(16, 2))
    torch.manual_seed(0)
    for p in single.parameters():
        torch.nn.init.normal_(p, std=0.3)
    train(single, mse, [Regression()], [1.0], config, tmp_path / "single", collate)
    ddp = torch.nn.Sequential(torch.nn.Linear(8, 16), torch.nn.Tanh(), torch.nn.Linear(16, 2))
    load_weights(ddp, latest_checkpoint(tmp_path / "ddp"))
    for p, q in zip(single.state_dict().values(), ddp.state_dict().values(), strict=True):
        torch.testing.assert_close(p, q, atol=1e-6, rtol=1e-5)
