"""Positive controls: their settings compose with params.yaml into a valid one-task pipeline, and bad settings
are named."""

from __future__ import annotations

from pathlib import Path

import pytest

from vkt_envs.seeds import EVALUATION
from vkt_pipeline.control import control_params, load_control, summary_lines
from vkt_pipeline.params import ParamsError
from vkt_pipeline.profiles import load_params

ROOT = Path(__file__).parents[2]


@pytest.mark.parametrize("env", ["metaworld", "kuka", "calvin", "aloha"])
def test_every_control_composes_a_one_task_pipeline_from_the_default_profile(env):
    control = load_control(env, ROOT / "controls.yaml")
    params = control_params(load_params(ROOT / "params.yaml"), env, control)
    assert list(params.environments) == [env]
    settings = params.environments[env]
    assert settings.tasks == (control.task,) and settings.demos_per_task == control.demos
    assert settings.eval_episodes == control.episodes and settings.eval_start_seed in EVALUATION
    assert {run: (r.variant, r.envs) for run, r in params.runs.items()} == {
        "vkt_control": ("vkt", (env,)),
        "bct_control": ("bct", (env,)),
    }
    assert sorted(params.policies) == [f"bct_control-{env}", f"vkt_control-{env}"]
    assert params.image_free_seeds == (params.seed,)  # one reference fit, though the profile's Table 1 has two
    assert params.pretrain_train.steps == control.pretrain_steps and params.head_train.steps == control.head_steps
    default = load_params(ROOT / "params.yaml")
    assert params.model == default.model and params.samples == default.samples  # the pipeline's own model


def test_bad_control_settings_are_named(tmp_path):
    controls = tmp_path / "controls.yaml"
    controls.write_text("metaworld: {task: push, demos: 3, episodes: 2, pretrain_step: 5, head_steps: 5, target: 1}\n")
    with pytest.raises(ParamsError, match=r"metaworld\.pretrain_step: no such field"):
        load_control("metaworld", controls)
    with pytest.raises(ValueError, match=r"no control for environment 'kukka'"):
        load_control("kukka", controls)
    controls.write_text("metaworld: {task: push, demos: 3}\n")
    with pytest.raises(ParamsError, match=r"metaworld\.episodes: a value is required"):
        load_control("metaworld", controls)
    with pytest.raises(FileNotFoundError, match=r"missing\.yaml"):
        load_control("metaworld", tmp_path / "missing.yaml")


def test_a_control_of_an_environment_params_lack_is_refused():
    control = load_control("metaworld", ROOT / "controls.yaml")
    params = load_params(ROOT / "params.yaml")
    with pytest.raises(ValueError, match="unknown environment 'nowhere'"):
        control_params(params, "nowhere", control)


def test_summary_lines_are_name_value_pairs():
    record = {
        "env": "kuka",
        "success_vkt": 0.75,
        "success_bct": 0.5,
        "minutes": {"record": 1.0, "train_vkt": 2.0, "evaluate": 3.0},
        "target_met": True,
    }
    assert summary_lines(record) == [
        "kuka_success_vkt: 0.750",
        "kuka_success_bct: 0.500",
        "kuka_train_minutes: 3.0",
        "kuka_evaluate_minutes: 3.0",
        "kuka_target_met: 1",
    ]
