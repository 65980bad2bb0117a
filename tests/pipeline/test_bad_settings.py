"""Bad settings and bad records refused where they enter, naming what is wrong: every params error names its path
and what was expected (types included, at load), evaluation limits are checked, records are valid JSON, a damaged
record names its file, and the CLI answers a user error with one line and exit status 2."""

from __future__ import annotations

import copy
import json
import logging
import math
import subprocess
import sys
import types
from dataclasses import asdict
from pathlib import Path

import pytest
import yaml

from helpers.toy_env import GoalExpert, register_toy, toy_params
from vkt_core.records import write_record
from vkt_envs.evaluation import EpisodeResult, evaluate_tasks
from vkt_pipeline.cli import main
from vkt_pipeline.params import Params, ParamsError
from vkt_pipeline.profiles import load_params
from vkt_pipeline.stages.aggregate import aggregate
from vkt_pipeline.workspace import eval_record

ROOT = Path(__file__).resolve().parents[2]
DEFAULT = yaml.safe_load((ROOT / "params.yaml").read_text())


def _set(path: str, text: str):
    """An edit of params.yaml: the YAML `text` (read as YAML reads it) at the dotted `path`."""

    def edit(raw: dict) -> None:
        *parents, key = path.split(".")
        for name in parents:
            raw = raw[name]
        raw[key] = yaml.safe_load(text)

    return edit


BAD_SETTINGS = [  # (path, YAML value, the message's pattern)
    ("pretrain.train.lr", "1e-3", r"pretrain\.train\.lr: expected a number, got '1e-3' \(YAML reads 1e-3 as a string: "
     r"write 1\.0e-3\)"),
    ("pretrain.train.lr", "fast", r"pretrain\.train\.lr: expected a number, got 'fast'$"),
    ("seed", "zero", r"params seed: expected an integer, got 'zero'"),
    ("device", "gpu", r"params device: expected one of \('auto', 'cuda', 'cpu'\), got 'gpu'"),
    ("device", "null", r"params device: expected one of \('auto', 'cuda', 'cpu'\), got None"),
    ("devcie", "cuda", r"params devcie: no such field; did you mean 'device'\?"),  # a misspelt key: no silent auto
    ("pretrain.train.stpes", "300", r"pretrain\.train\.stpes: no such field; did you mean 'steps'\?"),
    ("pretrain.train.steps", "0", r"pretrain\.train\.steps must be a positive integer, got 0"),
    ("pretrain.train.seed", "3", r"pretrain\.train\.seed: expected no value \(the top-level seed sets it\)"),
    ("pretrain.train.keep_steps", "100", r"pretrain\.train\.keep_steps: expected a list of integers, got 100"),
    ("heads.train.batch_size", "16.5", r"heads\.train\.batch_size: expected an integer, got 16\.5"),
    ("heads.train.min_lr", "0.5", r"heads\.train\.min_lr must lie in \(0, lr=0\.001\], got 0\.5"),
    ("image_free.train.lr", "1e-3", r"image_free\.train\.lr: expected a number, got '1e-3' \(YAML reads"),
    ("openx.finetune.warmup", "5", r"openx\.finetune\.warmup: no such field; did you mean 'warmup_steps'\?"),
    ("samples.n_point", "32", r"samples\.n_point: no such field; did you mean 'n_points'\?"),
    ("samples.horizon", "'8'", r"samples\.horizon: expected an integer, got '8' \(a string: write the number without"),
    ("execution.exectue", "4", r"execution\.exectue: no such field; did you mean 'execute'\?"),
    ("execution.ensemble", "1", r"execution\.ensemble: expected true or false, got 1"),
    ("model.vision.widht", "64", r"model\.vision\.widht: no such field; did you mean 'width'\?"),
    ("model.vision.heads", "3", r"model\.vision\.heads: expected a divisor of width=64, got 3"),
    ("model.vision.lora_dropout", "'0.1'", r"model\.vision\.lora_dropout: expected a number, got '0\.1'"),
    ("model.loss.backend", "emd", r"model\.loss\.backend: expected one of \('exact', 'sinkhorn', 'pot', 'chamfer'\)"),
    ("model.preset", "tiny", r"model\.preset: expected one of \['default', 'paper', 'smoke'\], got 'tiny'"),
    ("pretrain.augment", "{kuka: {degrees: '5'}}", r"pretrain\.augment\.kuka\.degrees: expected a number, got '5'"),
    ("pretrain.runs.vkt_general.steps", "-1", r"pretrain\.runs\.vkt_general\.steps: expected a positive integer or"),
    ("environments.metaworld.eval_max_steps", "-3", r"environments\.metaworld\.eval_max_steps: expected a positive "
     r"integer or null, got -3"),
    ("environments.aloha.eval_workers", "0", r"environments\.aloha\.eval_workers: expected a positive integer or null"),
    ("environments.aloha.options.camras", "[top]", r"environments\.aloha\.options\.camras: no such field; did you "
     r"mean 'cameras'\?"),  # was refused only when prepare made the environment, after --fresh deleted data/aloha
    ("environments.kuka.record_options.record_frame", "true", r"environments\.kuka\.record_options\.record_frame: "
     r"no such field; did you mean 'record_frames'\?"),
    ("environments.aloha.options.width", "0", r"environments\.aloha\.options\.width must be a positive integer"),
    ("environments.aloha.env", "alhoa", r"environments\.aloha\.env: unknown environment 'alhoa'; did you mean "
     r"'aloha'\?"),
    ("environments.metaworld.tasks", "[push, basketball, push]", r"environments\.metaworld\.tasks: expected a list "
     r"of distinct task names"),
    ("policies.vkt_general-aloha.data_fraction", "'0.5'", r"policies\.vkt_general-aloha\.data_fraction: expected a "
     r"number, got '0\.5'"),
]  # fmt: skip


@pytest.mark.parametrize(("path", "text", "message"), BAD_SETTINGS, ids=[f"{p}={t}" for p, t, _ in BAD_SETTINGS])
def test_every_settings_error_names_its_params_path_at_load(path, text, message):
    raw = copy.deepcopy(DEFAULT)
    _set(path, text)(raw)
    with pytest.raises(ParamsError, match=message):
        Params.parse(raw)


def test_the_good_spellings_load():
    raw = copy.deepcopy(DEFAULT)
    for path, text in (("pretrain.train.lr", "1.0e-3"), ("heads.train.lr", "1"), ("environments.aloha.eval_workers",
                       "null"), ("environments.metaworld.eval_max_steps", "1")):  # fmt: skip
        _set(path, text)(raw)
    params = Params.parse(raw)
    assert params.pretrain_train.lr == 0.001 and params.head_train.lr == 1  # an integer is a number


def test_the_cli_answers_a_settings_error_with_one_line(tmp_path):
    raw = copy.deepcopy(DEFAULT)
    raw["pretrain"]["train"]["lr"] = "fast"
    (tmp_path / "params.yaml").write_text(yaml.safe_dump(raw))
    done = subprocess.run(
        [sys.executable, "-m", "vkt_pipeline.cli", "--params", str(tmp_path / "params.yaml"), "aggregate"],
        capture_output=True, text=True, cwd=tmp_path,
    )  # fmt: skip
    lines = [line for line in done.stderr.splitlines() if " vkt: " in line]  # not PyOpenGL's import notice
    assert done.returncode == 2 and len(lines) == 1 and "Traceback" not in done.stderr, done.stderr
    assert lines[0].endswith(" vkt: vkt aggregate: params pretrain.train.lr: expected a number, got 'fast'")


@pytest.fixture
def toy(tmp_path, monkeypatch):
    """A workspace of the toy planar arm: params.yaml with one environment and one policy, a policy folder."""
    monkeypatch.chdir(tmp_path)
    make_env = register_toy(monkeypatch, tmp_path / "robot")
    raw = toy_params({"eval_repeats": 1, "eval_episodes": 2, "eval_workers": 1})
    (tmp_path / "params.yaml").write_text(json.dumps(raw))
    folder = tmp_path / "policy"
    folder.mkdir()
    (folder / "policy.json").write_text(json.dumps({"env": "toy"}))  # never loaded: the limits are checked first
    return types.SimpleNamespace(make_env=make_env, params=load_params(tmp_path / "params.yaml"), policy=folder)


@pytest.mark.parametrize(
    ("limits", "message"),
    [
        ({"episodes": 0}, r"episodes must be an integer of at least 1, got 0"),
        ({"max_steps": -3}, r"max_steps must be an integer of at least 1 or None \(the default\), got -3"),
        ({"max_steps": 0}, r"max_steps must be an integer of at least 1 or None"),  # not read as "no limit"
        ({"workers": 0}, r"workers must be an integer of at least 1 or None"),
    ],
)
def test_evaluation_limits_are_checked_before_anything_runs(toy, limits, message):
    settings = {"episodes": 2, "start_seed": 5, "workers": 1, "max_steps": None} | limits
    with pytest.raises(ValueError, match=message):
        evaluate_tasks(toy.make_env, GoalExpert, ["reach"], **settings)


def test_vkt_eval_with_no_episodes_fails_with_one_line(toy, caplog):
    with caplog.at_level(logging.ERROR, logger="vkt"), pytest.raises(SystemExit) as exit_:
        main(["rollout", str(toy.policy), "--episodes", "0"])  # was: `success_rate = nan`, exit status 0
    assert exit_.value.code == 2
    assert "vkt rollout: episodes must be an integer of at least 1, got 0" in caplog.text


def test_vkt_eval_refuses_a_task_named_twice(toy, caplog):
    with caplog.at_level(logging.ERROR, logger="vkt"), pytest.raises(SystemExit) as exit_:
        main(["rollout", str(toy.policy), "--tasks", "reach", "fold", "reach"])  # was: reach's seeds counted twice
    assert exit_.value.code == 2
    assert "vkt rollout: toy: tasks ['reach'] given more than once; name each task once" in caplog.text


def test_a_record_never_holds_nan_or_infinity(tmp_path):
    empty = EpisodeResult(seed=1, success=False, steps=0, max_reward=-math.inf)  # what 0 steps made
    with pytest.raises(ValueError, match=r"run\.json: episodes\[0\]\.max_reward is -inf, not a finite number"):
        write_record(tmp_path / "run.json", {"env": "toy", "episodes": [asdict(empty)]})
    assert not list(tmp_path.iterdir())  # nothing written, not even a temporary file
    done = EpisodeResult(seed=1, success=True, steps=4, max_reward=-0.5)
    record = {"env": "toy", "value": 1.0, "episodes": [asdict(done)]}
    write_record(tmp_path / "run.json", record)
    assert json.loads((tmp_path / "run.json").read_text()) == record


def test_a_truncated_record_is_named_by_aggregate(toy):
    params = Params.parse({**toy.params.raw, "policies": {}, "image_free": {"train": {"steps": 10}}})
    path = eval_record("image_free-toy", 0)
    path.parent.mkdir(parents=True)
    path.write_text('{"policy": "image_free-toy", "env": "toy", "repeat": 0, "metric": "succ')  # cut short
    with pytest.raises(ValueError, match=r"results/eval/image_free-toy/repeat_0\.json: not a valid JSON record"):
        aggregate(params)
    path.write_text(json.dumps({"policy": "image_free-toy", "env": "toy"}))
    with pytest.raises(ValueError, match=r"repeat_0\.json: not an evaluation record \(KeyError: 'repeat'\)"):
        aggregate(params)
