"""Environments by name, each with its typed entry. An environment package registers one `Environment` as its
`ENVIRONMENT`: how to make the environment and its expert, and the protocol and recorder of its own where it has
them. Packages are imported only when asked for, so naming one never loads the others' simulators.

    from vkt_envs.registry import EnvFactory, environment
    entry = environment("calvin")                      # the Environment of vkt_envs.calvin
    entry.config(width=200, height=200)                # its options, checked (CalvinConfig)
    results = entry.protocol(EnvFactory("calvin", {"render": False}), entry.make_expert, tasks, 10, start_seed)
"""

from __future__ import annotations

import importlib
from collections.abc import Callable, Iterator, Mapping, Sequence
from dataclasses import dataclass, field
from types import ModuleType
from typing import TYPE_CHECKING, Any, Protocol

from vkt_core.evaluation import EvaluationRecord
from vkt_core.interfaces import Env, ExpertFactory, Policy
from vkt_core.names import did_you_mean

if TYPE_CHECKING:
    from vkt_data import Episode

ENVIRONMENTS = {
    "aloha": "vkt_envs.aloha",  # gym-aloha cube transfer (MuJoCo), the paper's own environment
    "metaworld": "vkt_envs.metaworld",  # 17 Meta-World tasks under the RLBench protocol (MuJoCo)
    "calvin": "vkt_envs.calvin",  # Calvin-protocol tabletop, Franka Panda (PyBullet)
    "kuka": "vkt_envs.kuka",  # Kuka iiwa pick-and-place (PyBullet)
    "calvin_d": "vkt_envs.calvin_d",  # the real CALVIN D (calvin_env), where calvin_env is installed
}


class EvaluateProtocol(Protocol):
    """An evaluation protocol: `episodes` seeded from `start_seed` over `tasks`, in `workers` processes that each
    build an environment with `make_env()` and a policy with `make_policy(env)`; what they measured, as the one
    record every protocol returns (`vkt_core.evaluation.EvaluationRecord`)."""

    def __call__(
        self,
        make_env: Callable[[], Env],
        make_policy: Callable[[Env], Policy],
        tasks: Sequence[str],
        episodes: int,
        start_seed: int,
        workers: int | None = None,
        max_steps: int | None = None,
    ) -> EvaluationRecord: ...


class RecordDataset(Protocol):
    """An environment's own demonstrations (play data, macro actions: the one recorder, `recording.record_tasks`,
    with a rollout of its own; CALVIN's dataset for calvin_d): (index, episode) pairs, the first `skip` left out (a
    resumed recording), from seeds of `seeds` (vkt_envs.seeds: DEMONSTRATION or VALIDATION).
    """

    def __call__(
        self,
        env: Env,
        tasks: Sequence[str] = (),
        demos_per_task: int = ...,
        seed: int = 0,
        n_points: int = 100,
        skip: int = 0,
        seeds: range = ...,
    ) -> Iterator[tuple[int, Episode]]: ...


@dataclass(frozen=True)
class Environment:
    """What an environment package provides, its `ENVIRONMENT`."""

    name: str  # its name in ENVIRONMENTS, and its environments' `Env.name`
    make_env: Callable[..., Env]  # options (the fields of `config`) -> an environment
    make_expert: ExpertFactory  # an environment -> its scripted expert
    config: type  # the dataclass of its options: params check them at load (vkt_pipeline.params)
    evaluate_protocol: EvaluateProtocol | None = None  # None: `vkt_envs.evaluation.evaluate_tasks` (per task)
    record_dataset: RecordDataset | None = None  # None: demonstrations of the expert, `recording.record_tasks`
    # what record_dataset records demos_per_task episodes of, where that is not the environment's tasks: Calvin's
    # play is one task, "play"; (): the tasks params list, else the environment's own
    recorded_tasks: tuple[str, ...] = ()

    @property
    def protocol(self) -> EvaluateProtocol:
        """The environment's evaluation protocol: its own, else the per-task one (RLBench's, also ALOHA's)."""
        if self.evaluate_protocol is not None:
            return self.evaluate_protocol
        from vkt_envs.evaluation import evaluate_tasks

        return evaluate_tasks


def _check_name(name: str) -> None:
    if name not in ENVIRONMENTS:
        hint = did_you_mean(name, ENVIRONMENTS, n=2)
        raise ValueError(f"unknown environment {name!r}{hint} (known: {', '.join(ENVIRONMENTS)})")


def environment_module(name: str) -> ModuleType:
    _check_name(name)
    return importlib.import_module(ENVIRONMENTS[name])


def environment(name: str) -> Environment:
    """The entry of environment `name`; a module registered without one is refused, named."""
    module = environment_module(name)
    entry = vars(module).get("ENVIRONMENT")
    if not isinstance(entry, Environment):
        raise TypeError(f"{module.__name__} (environment {name!r}) has no ENVIRONMENT = vkt_envs.registry.Environment")
    if entry.name != name:
        raise ValueError(f"{module.__name__}: its Environment is named {entry.name!r}, registered as {name!r}")
    return entry


def make_env(name: str, **options: Any) -> Env:
    return environment(name).make_env(**options)


def make_expert(name: str, env: Env) -> Policy:
    return environment(name).make_expert(env)


@dataclass(frozen=True)
class EnvFactory:
    """A picklable environment factory: `EnvFactory("calvin", {"render": False})()` is `make_env("calvin",
    render=False)`, made where it is called (so in the evaluators' worker processes only the name and the options
    travel). An unknown name is refused here, before any worker starts."""

    name: str
    options: Mapping[str, Any] = field(default_factory=dict)

    def __post_init__(self) -> None:
        _check_name(self.name)
        object.__setattr__(self, "options", dict(self.options))

    def __call__(self) -> Env:
        return make_env(self.name, **self.options)
