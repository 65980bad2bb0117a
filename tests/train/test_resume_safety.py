"""Resume safety: a changed config is refused (or started fresh on request), corrupt and non-finite checkpoints
are skipped with a warning naming the file, a diverging run writes no checkpoint, and what killed writes left
behind is removed."""

from __future__ import annotations

import json
import logging
import re
from dataclasses import replace

import pytest
import torch
from safetensors.torch import save_file

from helpers.regression import Regression, collate, mse  # the trainer tests' toy regression
from vkt_train import TrainConfig, latest_checkpoint, train
from vkt_train.checkpoint import save_checkpoint


def network(seed: int = 0) -> torch.nn.Module:
    torch.manual_seed(seed)
    return torch.nn.Sequential(torch.nn.Linear(8, 16), torch.nn.Dropout(0.1), torch.nn.Tanh(), torch.nn.Linear(16, 2))


CONFIG = TrainConfig(steps=30, batch_size=16, lr=1e-2, warmup_steps=5, checkpoint_every=10, log_every=5)


def fit(run, config: TrainConfig = CONFIG, loss=mse, seed: int = 0, **options):
    model = network(seed)
    result = train(model, loss, [Regression()], [1.0], config, run, collate, **options)
    return model, result


def same_weights(a: torch.nn.Module, b: torch.nn.Module) -> bool:
    return all(torch.equal(p, q) for p, q in zip(a.state_dict().values(), b.state_dict().values(), strict=True))


def names(folder) -> list[str]:
    return sorted(p.name for p in folder.iterdir())


@pytest.fixture(scope="module")
def uninterrupted(tmp_path_factory) -> torch.nn.Module:
    model, _ = fit(tmp_path_factory.mktemp("reference") / "run")
    return model


# --- 1. a changed config -------------------------------------------------------------------------------------


@pytest.mark.parametrize(
    ("changes", "old", "new"),
    [
        ({"lr": 0.02, "batch_size": 32}, "batch_size=16, lr=0.01", "batch_size=32, lr=0.02"),
        ({"steps": 40}, "steps=30", "steps=40"),
        ({"seed": 1, "grad_clip": None}, "grad_clip=1.0, seed=0", "grad_clip=null, seed=1"),
    ],
)
def test_a_changed_train_config_is_refused_naming_every_field(tmp_path, changes, old, new):
    run = tmp_path / "run"
    fit(run, stop_after=10)
    expected = (
        f"{run}: cannot resume: the checkpoint at step 10 was trained with {old}; the config now says {new}. "
        "Put the old values back to resume, or delete the folder or pass fresh=True to start again"
    )
    with pytest.raises(ValueError, match=re.escape(expected)):
        fit(run, replace(CONFIG, **changes))
    assert names(run / "checkpoints") == ["step_000010"]  # nothing ran
    saved = json.loads((run / "checkpoints" / "step_000010" / "checkpoint.json").read_text())
    assert saved["config"]["train"]["lr"] == CONFIG.lr


def test_a_finished_run_with_a_changed_record_is_refused(tmp_path):
    run, record = tmp_path / "run", {"model": {"dim": 16, "loss": {"backend": "exact"}}}
    fit(run, record=record)
    changed = {"model": {"dim": 32, "loss": {"backend": "exact", "blur": 0.1}}, "envs": ["a"]}
    with pytest.raises(ValueError, match=re.escape("step 30 was trained with model.dim=16, model.loss.blur=(absent)")):
        fit(run, record=changed)
    with pytest.raises(ValueError, match=re.escape('now says model.dim=32, model.loss.blur=0.1, envs=["a"]. ')):
        fit(run, record=changed)
    _, result = fit(run, record=record)  # the same record: the finished run is left as it is
    assert result.steps == 30 and result.checkpoint.name == "step_000030"


def test_logging_and_checkpoint_cadence_may_change_on_resume(tmp_path, uninterrupted):
    run = tmp_path / "run"
    fit(run, stop_after=17)
    cadence = replace(CONFIG, log_every=3, checkpoint_every=7, keep_steps=(21,), wandb="disabled")
    resumed, result = fit(run, cadence, seed=123)
    assert result.steps == 30 and same_weights(resumed, uninterrupted)


def test_fresh_deletes_the_checkpoints_and_starts_again(tmp_path):
    run = tmp_path / "run"
    fit(run, stop_after=20)
    changed = replace(CONFIG, lr=0.02)
    reference, _ = fit(tmp_path / "reference", changed)
    restarted, result = fit(run, changed, fresh=True)
    assert result.steps == 30 and same_weights(restarted, reference)
    assert names(run / "checkpoints") == ["step_000020", "step_000030"]
    saved = json.loads((run / "checkpoints" / "step_000020" / "checkpoint.json").read_text())
    assert saved["config"]["train"]["lr"] == 0.02  # written by the new run, not left from the old one
    rows = json.loads((run / "metrics.json").read_text())
    assert [r["step"] for r in rows] == [5, 10, 15, 20, 25, 30]


# --- 2. corrupt checkpoints ------------------------------------------------------------------------------------


def truncate(path) -> None:
    path.write_bytes(path.read_bytes()[: path.stat().st_size // 2])


def empty(path) -> None:
    path.write_bytes(b"")


@pytest.mark.parametrize(
    ("file", "damage", "error"),
    [
        ("model.safetensors", truncate, "does not read (SafetensorError"),
        ("training_state.pt", empty, "does not read ("),
        ("checkpoint.json", empty, "does not read (JSONDecodeError"),
    ],
)
def test_a_corrupt_checkpoint_is_named_and_the_run_falls_back_to_the_one_before(
    tmp_path, uninterrupted, caplog, file, damage, error
):
    run = tmp_path / "run"
    fit(run, stop_after=20)
    broken = run / "checkpoints" / "step_000020" / file
    damage(broken)
    with caplog.at_level(logging.WARNING, logger="vkt_train"):
        resumed, result = fit(run, seed=123)
    assert f"{broken} {error}" in caplog.text
    assert "falling back to the checkpoint before it" in caplog.text
    assert result.steps == 30 and same_weights(resumed, uninterrupted)  # resumed from step 10
    assert (run / "rejected" / "step_000020" / file).is_file()  # kept aside, never resumed from again
    assert names(run / "checkpoints") == ["step_000020", "step_000030"]


def test_without_an_intact_checkpoint_the_run_starts_again_and_says_so(tmp_path, uninterrupted, caplog):
    run = tmp_path / "run"
    fit(run, stop_after=10)
    truncate(run / "checkpoints" / "step_000010" / "model.safetensors")
    with caplog.at_level(logging.WARNING, logger="vkt_train"):
        restarted, result = fit(run)
    assert f"{run / 'checkpoints'}: no intact checkpoint is left; the run starts again from step 0" in caplog.text
    assert result.steps == 30 and same_weights(restarted, uninterrupted)


# --- 3. diverged runs ------------------------------------------------------------------------------------------


def poisoned_at(step: int):
    """The mse, finite at every step, whose gradient at `step` is NaN: the weights diverge a step before the
    loss does."""
    calls = []

    def loss_fn(model, batch):
        loss, logs = mse(model, batch)
        calls.append(None)
        if len(calls) == step + 1:
            weight = model[0].weight
            loss = loss + torch.sqrt(((weight - weight.detach()) ** 2).sum())  # zero, with a NaN gradient
        return loss, logs

    return loss_fn


def test_a_diverging_run_writes_no_checkpoint_and_the_rerun_resumes_before_it(tmp_path, uninterrupted):
    run = tmp_path / "run"
    with pytest.raises(FloatingPointError, match="the weights became non-finite by step 20"):
        fit(run, loss=poisoned_at(19))  # the update of step 19 makes the weights of checkpoint 20 NaN
    assert latest_checkpoint(run).name == "step_000010"
    resumed, result = fit(run, seed=123)
    assert result.steps == 30 and same_weights(resumed, uninterrupted)


def test_a_checkpoint_with_non_finite_weights_is_never_resumed_from(tmp_path, uninterrupted, caplog):
    run = tmp_path / "run"
    fit(run, stop_after=20)
    weights = run / "checkpoints" / "step_000020" / "model.safetensors"
    diverged = {k: torch.full_like(v, float("nan")) for k, v in network().state_dict().items()}
    save_file(diverged, weights)  # as an older trainer wrote it
    with caplog.at_level(logging.WARNING, logger="vkt_train"):
        resumed, result = fit(run, seed=123)
    assert f"{weights} holds non-finite weights: 0.bias, 0.weight, 3.bias and 1 more" in caplog.text
    assert result.steps == 30 and same_weights(resumed, uninterrupted)


def test_save_checkpoint_refuses_non_finite_weights(tmp_path):
    model = network()
    with torch.no_grad():
        model[3].bias[0] = float("inf")
    optimizer = torch.optim.AdamW(model.parameters())
    scheduler = torch.optim.lr_scheduler.LambdaLR(optimizer, lambda step: 1.0)
    with pytest.raises(FloatingPointError, match=r"step_000005: non-finite values in 3\.bias"):
        save_checkpoint(tmp_path, 5, model, optimizer, scheduler, {})
    assert names(tmp_path) == []


# --- 4. leftovers of killed writes -----------------------------------------------------------------------------


def test_leftovers_of_killed_writes_are_removed_and_never_resumed_from(tmp_path, uninterrupted):
    run = tmp_path / "run"
    fit(run, stop_after=10)
    checkpoints = run / "checkpoints"
    partial = checkpoints / ".step_000020.k1ll3d"  # a write killed half-way
    partial.mkdir()
    (partial / "model.safetensors").write_bytes(b"\x08\x00\x00\x00")
    (checkpoints / ".step_000030.a1b2c3").mkdir()  # killed before its first file
    (checkpoints / ".step_000010.replaced.x9").mkdir()  # an overwrite killed between its renames
    (run / ".metrics.q7w8e9.json").write_text("[{")  # a metrics write killed half-way
    resumed, result = fit(run, seed=123)
    assert result.steps == 30 and same_weights(resumed, uninterrupted)
    assert names(checkpoints) == ["step_000020", "step_000030"]
    assert names(run) == ["checkpoints", "metrics.json"]
