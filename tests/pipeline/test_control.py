"""Positive controls: their settings compose with params.yaml into a valid one-task pipeline, and bad settings
are named."""

from __future__ import annotations

import json
import re
from pathlib import Path

import imageio.v2 as imageio
import pytest

from helpers.toy_env import register_toy, toy_params
from vkt_core.configs import ConfigError
from vkt_envs.seeds import EVALUATION
from vkt_pipeline.cli import main
from vkt_pipeline.control import control_params, load_control, run_control, summary_lines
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
    with pytest.raises(ConfigError, match=r"metaworld\.pretrain_step: no such field; did you mean 'pretrain_steps'"):
        load_control("metaworld", controls)
    with pytest.raises(ValueError, match=r"no control for environment 'kukka'"):
        load_control("kukka", controls)
    controls.write_text("metaworld: {task: push, demos: 3}\n")
    with pytest.raises(ConfigError, match=r"metaworld\.episodes: expected a value \(the field is required\)"):
        load_control("metaworld", controls)
    with pytest.raises(FileNotFoundError, match=r"missing\.yaml"):
        load_control("metaworld", tmp_path / "missing.yaml")


KUKA = "kuka: {task: cup_into_blue_box, demos: 150, episodes: 20, pretrain_steps: 30, head_steps: 10, target: 0.7}"


@pytest.mark.parametrize(
    "edit, message",
    [
        (("demos: 150", "demos: 0"), r"controls\.yaml:kuka\.demos: expected a positive integer, got 0$"),
        (("target: 0.7", "target: 1.5"), r"kuka\.target: expected a success rate in \[0, 1\], got 1\.5$"),
        (
            ("head_steps: 10", "head_steps: '10'"),
            r"kuka\.head_steps: expected an integer, got '10' \(a string: write the number without quotes\)$",
        ),
        (("demos: 150, ", "demos: [150, "), r"controls\.yaml: not valid YAML at line 1, column \d+: "),
    ],
)
def test_a_bad_controls_file_is_named_by_the_key_it_holds(tmp_path, edit, message):
    controls = tmp_path / "controls.yaml"
    controls.write_text(KUKA.replace(*edit) + "\n")
    with pytest.raises(ConfigError, match=message):
        load_control("kuka", controls)


def test_vkt_control_answers_a_bad_controls_file_with_one_line(tmp_path, caplog):
    controls = tmp_path / "controls.yaml"
    controls.write_text(KUKA.replace("demos: 150", "demos: 0") + "\n")
    out = str(tmp_path / "work")
    with pytest.raises(SystemExit) as end:
        main(["--params", str(ROOT / "params.yaml"), "control", "kuka", "--controls", str(controls), "--out", out])
    assert end.value.code == 2
    [line] = [r.getMessage() for r in caplog.records if r.levelname == "ERROR"]
    assert re.fullmatch(r"vkt control: \S*controls\.yaml:kuka\.demos: expected a positive integer, got 0", line), line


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
        "held_out_l1_vkt": 0.41234,
        "minutes": {"record": 1.0, "train_vkt": 2.0, "evaluate": 3.0},
        "target_met": True,
    }
    assert summary_lines(record) == [
        "kuka_success_vkt: 0.750",
        "kuka_success_bct: 0.500",
        "kuka_held_out_l1_vkt: 0.4123",
        "kuka_train_minutes: 3.0",
        "kuka_evaluate_minutes: 3.0",
        "kuka_target_met: 1",
    ]


def test_a_control_runs_end_to_end_and_writes_its_record_in_its_folder(tmp_path, monkeypatch):
    """`run_control` on the toy arm, every phase: record, pretrain and fit both methods, fit the image-free
    reference (its params asking for two seeds, as the default profile's do), evaluate, film. "fold" sends one
    target for every seed, so every learned policy solves it: this checks the control's path and record, not how
    well a policy learns."""
    register_toy(monkeypatch, tmp_path / "robot")
    raw = toy_params(
        {"eval_workers": 1},
        execution={"execute": 2},
        image_free={"model": {"hidden": 32, "layers": 2}, "seeds": [0, 1], "train": {"steps": 50, "batch_size": 32}},
    )
    (tmp_path / "params.yaml").write_text(json.dumps(raw))
    (tmp_path / "controls.yaml").write_text(
        "toy: {task: fold, demos: 3, episodes: 3, pretrain_steps: 10, head_steps: 10, batch_size: 4, target: 0.5,"
        " validation_demos: 2}\n"
    )
    elsewhere = tmp_path / "cwd"
    elsewhere.mkdir()
    monkeypatch.chdir(elsewhere)
    record = run_control("toy", tmp_path / "out", tmp_path / "params.yaml", tmp_path / "controls.yaml")
    assert record["demonstrations"] == 3 and record["evaluation_seeds"] == [EVALUATION.start, EVALUATION.start + 2]
    assert {m: record[f"success_{m}"] for m in ("vkt", "bct", "image_free", "expert")} == dict.fromkeys(
        ("vkt", "bct", "image_free", "expert"), 1.0
    )
    assert record["target_met"] and all(len(episodes) == 3 for episodes in record["episodes"].values())
    assert json.loads((tmp_path / "out" / "control.json").read_text())["success_vkt"] == 1.0
    assert len(list((tmp_path / "out" / "data" / "validation" / "toy").glob("episode_*.h5"))) == 2
    for method in ("vkt", "bct", "image_free"):  # each policy's held-out action L1, beside its success
        assert 0 < record[f"held_out_l1_{method}"] < 10, (method, record[f"held_out_l1_{method}"])
    assert record["filmed"] == str(tmp_path / "out" / "control_toy.png")
    strip = imageio.imread(record["filmed"])
    assert strip.shape[0] == 128 + 4 and strip.shape[1] > 128  # frames enlarged from 32 px to 128, side by side
    assert list(elsewhere.iterdir()) == []  # nothing written outside the control's folder
