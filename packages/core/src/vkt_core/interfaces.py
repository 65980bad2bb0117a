"""The interfaces every environment, expert and policy follows (MuJoCo and PyBullet alike), as typing Protocols;
"protocol" alone, elsewhere, is an evaluation procedure (`vkt_envs.registry.EvaluateProtocol`). They live at the
bottom of the package graph, so that a policy (vkt_heads, vkt_baselines) names an Observation without installing
the simulators of vkt_envs.

An `Env` is gymnasium-style (reset with a seed, step with an action) and also exposes, for the current state,
each rendered camera as a vkt_chain `Camera` and the joint positions of its robot model, so the visual kinematic
chain of any step can be rendered. A `Policy` maps observations to action chunks; an expert is a `Policy` that
was built with privileged access to its environment (`make_expert(env)`).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Protocol, runtime_checkable

import numpy as np


@dataclass(frozen=True, eq=False)
class Observation:
    images: dict[str, np.ndarray]  # camera -> (H, W, 3) uint8; only the cameras the env was asked to render
    cameras: dict  # camera -> its vkt_chain.Camera, placed for the current state (core imports no other member)
    joint_positions: np.ndarray  # (J,) in the joint order of the env's vkt_chain robot model
    instruction: str
    step: int


@dataclass(frozen=True, eq=False)
class ActionSpace:
    low: np.ndarray  # (A,)
    high: np.ndarray  # (A,)
    names: tuple[str, ...]

    @property
    def size(self) -> int:
        return len(self.names)

    def check(self, action: np.ndarray, env: str) -> np.ndarray:
        """The action as float64 (A,), or a ValueError naming the environment and the expected shape."""
        action = np.asarray(action, dtype=np.float64)
        if action.shape != (self.size,):
            raise ValueError(f"{env}: action must have shape ({self.size},) for {list(self.names)}, got {action.shape}")
        if not np.all(np.isfinite(action)):
            raise ValueError(f"{env}: action contains NaN or infinity: {action}")
        return action


@dataclass(frozen=True, eq=False)
class StepResult:
    observation: Observation
    reward: float
    done: bool  # the episode ended (success, failure or the step limit)
    success: bool
    info: dict = field(default_factory=dict)


@runtime_checkable
class Env(Protocol):
    name: str  # "aloha", "metaworld", "calvin", "kuka"
    robot: str  # the vkt_chain robot spec (a shipped name or a YAML path)
    tasks: tuple[str, ...]
    camera_names: tuple[str, ...]  # the cameras this instance renders
    action_space: ActionSpace
    max_steps: int

    def reset(self, seed: int, task: str | None = None) -> Observation: ...
    def step(self, action: np.ndarray) -> StepResult: ...
    def close(self) -> None: ...


@runtime_checkable
class Policy(Protocol):
    def reset(self, instruction: str) -> None: ...
    def act(self, observation: Observation) -> np.ndarray:  # (k, A): a chunk of k actions, executed in order
        ...


@runtime_checkable
class ChainForecaster(Protocol):
    """A policy that also exposes the chains it predicted at its last `act` (for overlays on rollouts): an evaluator
    draws them when `isinstance(policy, ChainForecaster)` (vkt_heads' `DeployedPolicy` is one; an expert is not)."""

    def predicted_chains(self) -> dict[str, list]:  # camera -> vkt_chain.PointSets [current, forecast 1, ...]
        ...


ExpertFactory = Callable[[Env], Policy]


def check_task(task: str | None, tasks: tuple[str, ...], env: str) -> str:
    """`task` if the environment has it (the first task when None), else a ValueError listing the tasks."""
    if task is None:
        return tasks[0]
    if task not in tasks:
        raise ValueError(f"{env}: unknown task {task!r}; expected one of {list(tasks)}")
    return task


def check_cameras(requested: tuple[str, ...], available: tuple[str, ...], env: str) -> tuple[str, ...]:
    unknown = [c for c in requested if c not in available]
    if unknown or not requested:
        raise ValueError(f"{env}: unknown cameras {unknown or list(requested)}; expected some of {list(available)}")
    return tuple(requested)
