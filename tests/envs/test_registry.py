"""The registry's contract: every registered environment has a typed entry that meets it, one picklable factory
builds any of them, and forecasting policies are told apart by type, not by probing."""

from __future__ import annotations

import inspect
import pickle
import sys
import types

import pytest

from helpers.toy_env import GoalExpert, MakeToy, StandStill, ToyOptions, write_robot
from vkt_core.configs import ConfigError
from vkt_core.interfaces import ChainForecaster, Policy
from vkt_envs import registry
from vkt_envs.evaluation import evaluate_tasks, run_in_workers
from vkt_envs.registry import ENVIRONMENTS, EnvFactory, Environment, environment

PROTOCOL = inspect.signature(registry.EvaluateProtocol.__call__)
RECORDER = inspect.signature(registry.RecordDataset.__call__)


def _parameters(signature: inspect.Signature) -> list[str]:
    return [name for name in signature.parameters if name != "self"]


@pytest.mark.parametrize("name", list(ENVIRONMENTS))
def test_every_registered_environment_meets_the_entry_contract(name):
    entry = environment(name)
    assert isinstance(entry, Environment) and entry.name == name
    assert callable(entry.make_env) and callable(entry.make_expert)
    # the pipeline calls the optional ones positionally and by these names: their parameters must be the protocol's
    if entry.evaluate_protocol is not None:
        assert _parameters(inspect.signature(entry.evaluate_protocol)) == _parameters(PROTOCOL)
    if entry.record_dataset is not None:
        assert _parameters(inspect.signature(entry.record_dataset)) == _parameters(RECORDER)
    assert entry.protocol is (entry.evaluate_protocol or evaluate_tasks)


@pytest.fixture
def toy(tmp_path, monkeypatch):
    """A registered toy environment (simulator-free), its entry in a module of its own."""
    spec = str(write_robot(tmp_path / "robot"))
    module = types.ModuleType("toy_environment")
    module.ENVIRONMENT = Environment("toy", lambda **options: MakeToy(spec)(), GoalExpert, ToyOptions)
    monkeypatch.setitem(sys.modules, "toy_environment", module)
    monkeypatch.setitem(ENVIRONMENTS, "toy", "toy_environment")
    return module


def test_env_factory_builds_through_the_registry_and_pickles(toy):
    options = {"seed_offset": 3}
    factory = EnvFactory("toy", options)
    options["seed_offset"] = 4  # the factory keeps its own copy
    assert factory.options == {"seed_offset": 3}
    assert pickle.loads(pickle.dumps(factory)) == factory
    env = EnvFactory("toy")()
    assert env.name == "toy" and registry.make_expert("toy", env).__class__ is GoalExpert
    record = environment("toy").protocol(EnvFactory("toy"), GoalExpert, ["reach"], 2, 7, workers=1)
    assert record.metric == "success_rate" and [e["seed"] for e in record.episodes] == [7, 8]


def test_unknown_names_and_modules_without_an_entry_are_refused(toy, monkeypatch):
    with pytest.raises(ValueError, match=r"unknown environment 'calvn'; did you mean 'calvin'"):
        EnvFactory("calvn")  # at once, not in a worker process
    bare = types.ModuleType("bare_environment")
    bare.make_env = lambda **options: None
    monkeypatch.setitem(sys.modules, "bare_environment", bare)
    monkeypatch.setitem(ENVIRONMENTS, "bare", "bare_environment")
    with pytest.raises(TypeError, match=r"bare_environment \(environment 'bare'\) has no ENVIRONMENT"):
        environment("bare")
    monkeypatch.setitem(ENVIRONMENTS, "other", "toy_environment")
    with pytest.raises(ValueError, match=r"its Environment is named 'toy', registered as 'other'"):
        environment("other")


@pytest.mark.sim
def test_env_factory_builds_in_spawned_workers():
    # a registered environment, so that a spawned worker finds it by name; one job per worker, then compared
    factory = EnvFactory("kuka", {"render": False, "width": 32, "height": 32})
    names = run_in_workers(factory, _stand_still, _describe, [(0,), (1,)], workers=2)
    assert names == [("kuka", (32, 32))] * 2


def _stand_still(env):
    return StandStill()


def _describe(env, policy, _):
    return env.name, (env.config.width, env.config.height)


class Forecaster(StandStill):
    def predicted_chains(self):
        return {}


def test_forecasting_policies_are_told_apart_by_type():
    assert isinstance(Forecaster(), ChainForecaster) and isinstance(Forecaster(), Policy)
    assert not isinstance(StandStill(), ChainForecaster) and isinstance(StandStill(), Policy)
    assert not isinstance(GoalExpert(None), ChainForecaster)


def test_an_environments_options_go_through_the_same_checks():
    with pytest.raises(ConfigError, match=r"^kuka options\.widht: no such field; did you mean 'width'\?"):
        registry.make_env("kuka", widht=64)
    with pytest.raises(ConfigError, match=r"^kuka options\.width: expected an integer, got 64\.5$"):
        registry.make_env("kuka", width=64.5)
    with pytest.raises(ConfigError, match=r"^kuka options\.distractors must be an integer in \[0, 8\]"):
        registry.make_env("kuka", distractors=9)
