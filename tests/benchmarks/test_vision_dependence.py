"""benchmarks/vision_dependence.py: on the toy planar arm, through the pipeline's stages, the image-free reference
solves the task whose goal is fixed and fails the one whose goal only the image shows, so only the latter needs
vision; the thresholds and the lines of a protocol that is no success rate (Calvin's)."""

from __future__ import annotations

import importlib.util
import json
import re
from pathlib import Path

import pytest
import yaml

from helpers.toy_env import register_toy, toy_params
from vkt_envs.seeds import EVALUATION
from vkt_pipeline.profiles import load_params

ROOT = Path(__file__).resolve().parents[2]

_spec = importlib.util.spec_from_file_location("vision_dependence", ROOT / "benchmarks" / "vision_dependence.py")
vision_dependence = importlib.util.module_from_spec(_spec)
_spec.loader.exec_module(vision_dependence)


@pytest.fixture
def toy_params_file(tmp_path, monkeypatch):
    """The toy arm in the registry and a params file of it alone (6 demonstrations per task), with the default
    profile's image-free reference (its steps cut to 600 on the command line)."""
    register_toy(monkeypatch, tmp_path / "robot")
    raw = toy_params(
        {"demos_per_task": 6, "eval_repeats": 3, "eval_episodes": 2},
        execution={"execute": 2},
        image_free=load_params(ROOT / "params.yaml").raw["image_free"],  # the default profile's reference
    )
    path = tmp_path / "params.yaml"
    path.write_text(yaml.safe_dump(raw))  # JSON's 3e-06 (image_free.train.min_lr) is a string to YAML
    return path


def test_only_the_task_whose_goal_the_image_shows_needs_vision(toy_params_file, tmp_path, capsys):
    out = tmp_path / "out"
    argv = ["toy", "--tasks", "reach,fold", "--episodes", "8", "--params", str(toy_params_file), "--out", str(out)]
    records = vision_dependence.main([*argv, "--image-free-steps", "600"])
    lines = dict(re.findall(r"^(\S+ [a-z_]+): (.*)$", capsys.readouterr().out, flags=re.MULTILINE))
    # "reach" draws its goal from the seed (only the image shows it); "fold" has one goal for every seed
    assert float(lines["toy/reach image_free_success"]) <= 0.15 and float(lines["toy/reach expert_success"]) == 1
    assert lines["toy/reach needs_vision"] == "1"
    assert float(lines["toy/fold image_free_success"]) >= 0.75 and float(lines["toy/fold expert_success"]) == 1
    assert lines["toy/fold needs_vision"] == "0"
    assert lines["toy/reach demos"] == "6" and lines["toy/fold episodes"] == "8"
    assert float(lines["toy/reach minutes"]) >= 0
    reach = records[0]
    assert reach["tasks"] == ["reach"] and reach["demonstrations"] == 6  # one task's demonstrations only
    seeds = [e["seed"] for e in reach["results"]["image_free"]["episodes"]]
    assert seeds == list(range(EVALUATION.start, EVALUATION.start + 8))  # never-demonstrated seeds
    assert json.loads((out / "reach-6demos" / "vision_dependence.json").read_text())["needs_vision"] is True
    assert (out / "fold-6demos" / "runs" / "policies" / "image_free-toy" / "policy.json").is_file()


def test_more_demonstrations_are_a_measurement_of_their_own(toy_params_file, tmp_path, capsys):
    out = tmp_path / "out"
    argv = ["toy", "--tasks", "fold", "--episodes", "2", "--params", str(toy_params_file), "--out", str(out)]
    (record,) = vision_dependence.main([*argv, "--demos", "2", "--image-free-steps", "50"])
    assert record["demonstrations"] == 2 and (out / "fold-2demos").is_dir()
    assert "toy/fold demos: 2" in capsys.readouterr().out.splitlines()


def test_the_thresholds():
    assert vision_dependence.needs_vision(0.15, 0.90)  # 3 of 20 and 18 of 20 pass
    assert not vision_dependence.needs_vision(0.20, 1.0)  # the image-free reference solves too much
    assert not vision_dependence.needs_vision(0.0, 0.85)  # the expert fails too often


def test_a_protocol_that_is_no_success_rate_is_printed_under_its_own_name():
    record = {
        "label": "calvin",
        "metric": "average_length",
        "image_free": 1.2,
        "expert": 4.95,
        "demos_per_task": 12,
        "episodes": 10,
        "minutes": {"record": 1.0, "fit_image_free": 0.5, "evaluate_image_free": 2.0, "evaluate_expert": 3.0},
        "per_task": {"image_free": {"open_drawer": 1.0}, "expert": {"open_drawer": 1.0}},
    }
    assert vision_dependence.summary_lines(record) == [
        "calvin image_free_sequence_length: 1.20",
        "calvin expert_sequence_length: 4.95",
        "calvin demos: 12",
        "calvin episodes: 10",
        "calvin minutes: 6.5",
    ]


def test_params_are_reduced_to_one_environment_and_task():
    base = load_params(ROOT / "params.yaml")
    params = vision_dependence.task_params(base, "metaworld", "sweep-into", 30, 20, 100, 200, 1, {"cameras": ["front"]})
    assert list(params.environments) == ["metaworld"] and not params.runs and not params.policies
    settings = params.environments["metaworld"]
    assert settings.tasks == ("sweep-into",) and settings.demos_per_task == 30 and settings.eval_episodes == 20
    assert settings.eval_repeats == 1 and settings.eval_workers == 1 and settings.eval_max_steps == 200
    assert settings.options["cameras"] == ["front"] and settings.options["width"] == 64  # the rest is params'
    assert params.raw["image_free"]["train"]["steps"] == 100
    assert params.model == base.model and params.samples == base.samples
    with pytest.raises(ValueError, match="unknown environment 'nowhere'"):
        vision_dependence.task_params(base, "nowhere", None)
