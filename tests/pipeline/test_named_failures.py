"""Failures the command line names in words before anything runs: a folder it needs that is a file, a policy
asked to act in another environment than the one it was fitted for, an ad hoc seed outside the evaluation range
(the warning says what is true of it), a pretraining run without checkpoints."""

from __future__ import annotations

import json
import logging
import re

import pytest

from helpers.toy_env import register_toy, toy_params
from vkt_pipeline.cli import main
from vkt_pipeline.policies import backbone_checkpoint
from vkt_pipeline.profiles import load_params
from vkt_pipeline.stages.evaluate import evaluate_adhoc


@pytest.fixture
def toy(tmp_path, monkeypatch):
    """A workspace of the toy arm with a second environment of another simulator, and a toy policy's folder."""
    monkeypatch.chdir(tmp_path)
    register_toy(monkeypatch, tmp_path / "robot")
    raw = toy_params({"eval_repeats": 1, "eval_episodes": 1, "eval_workers": 1, "demos_per_task": 1})
    raw["environments"]["aloha"] = {"env": "aloha"}
    (tmp_path / "params.yaml").write_text(json.dumps(raw))
    folder = tmp_path / "runs" / "policies" / "vkt-toy"
    folder.mkdir(parents=True)
    (folder / "policy.json").write_text(json.dumps({"env": "toy"}))  # never loaded: each refusal comes first
    return tmp_path


def _one_line(caplog, argv: list[str]) -> str:
    with caplog.at_level(logging.ERROR, logger="vkt"), pytest.raises(SystemExit) as end:
        main(argv)
    assert end.value.code == 2
    [line] = [r.getMessage() for r in caplog.records if r.levelname == "ERROR"]
    return line


@pytest.mark.parametrize(
    ("argv", "file"), [(["prepare", "toy"], "data/toy"), (["evaluate", "vkt-toy"], "results/eval/vkt-toy")]
)
def test_a_file_where_a_folder_goes_is_named(toy, caplog, argv, file):
    (toy / file).parent.mkdir(parents=True, exist_ok=True)
    (toy / file).write_text("")
    assert _one_line(caplog, argv) == f"vkt {argv[0]}: expected a folder, found a file: {file}"


def test_a_policy_is_evaluated_only_where_it_was_fitted(toy, caplog):
    line = _one_line(caplog, ["rollout", "vkt-toy", "--env", "aloha", "--episodes", "1"])
    assert line.startswith("vkt rollout: policy vkt-toy was fitted for environment 'toy', not 'aloha'"), line


@pytest.mark.parametrize(
    ("seed", "warning"),
    [
        (2**31, r"seed 2147483648 is a validation seed \(vkt_envs\.seeds\): held-out demonstrations, on which "
         r"nothing trains, were recorded on it; the evaluate stage never uses it"),
        (2**32, r"seed 4294967296 lies beyond every seed range of vkt_envs\.seeds: no demonstration used it, nor "
         r"does the evaluate stage"),
        (7, r"seed 7 is a demonstration seed \(vkt_envs\.seeds\): the policy may have been shown its layout"),
    ],
)  # fmt: skip
def test_an_ad_hoc_seed_outside_the_evaluation_range_is_described_truly(toy, caplog, seed, warning):
    with caplog.at_level(logging.WARNING), pytest.raises(FileNotFoundError, match="no policy 'nowhere'"):
        evaluate_adhoc(load_params(toy / "params.yaml"), "nowhere", start_seed=seed)
    [message] = [r.getMessage() for r in caplog.records if r.levelname == "WARNING"]
    assert re.fullmatch(f"vkt rollout: {warning}", message), message


def test_a_run_without_checkpoints_is_named(tmp_path):
    with pytest.raises(FileNotFoundError, match=r"pretraining run \S+ has no checkpoint; run its pretrain stage"):
        backbone_checkpoint(tmp_path / "run")


def test_a_policy_folder_of_an_unknown_method_is_named_with_the_methods_that_load(tmp_path):
    from vkt_heads import ExecutionConfig
    from vkt_pipeline.policies import LoadPolicy, build_model

    (tmp_path / "policy.json").write_text(json.dumps({"method": "bcx", "env": "toy"}))
    message = r"policy\.json: no policy loads with method 'bcx'; did you mean 'bct'\? "
    message += r"\(expected \['vkt', 'bct', 'image_free'\]\)"
    with pytest.raises(ValueError, match=message):
        LoadPolicy(str(tmp_path), ExecutionConfig(), "cpu")(env=None)
    with pytest.raises(ValueError, match=r"method 'bcx'; did you mean 'bct'\? \(expected \['vkt', 'bct'\]\)"):
        build_model(tmp_path)  # the image-free reference has no network of this kind
