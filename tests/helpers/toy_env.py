"""A toy environment that follows the interfaces without a simulator: a planar two-link arm seen from above.

The image is the arm's own chain drawn as white dots, so recordings and rollouts can be checked exactly. The
expert knows the goal; the action is an absolute joint target, approached at most 0.2 rad per step.
"""

from __future__ import annotations

import sys
import types
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import torch

from vkt_chain import Camera, load_robot_spec, render_chain
from vkt_core.interfaces import ActionSpace, Observation, StepResult, check_task
from vkt_envs import registry

URDF = """<robot name="planar">
  <link name="base"/><link name="upper"/><link name="fore"/><link name="tip"/>
  <joint name="shoulder" type="revolute"><parent link="base"/><child link="upper"/>
    <axis xyz="0 0 1"/><limit lower="-3" upper="3" effort="1" velocity="1"/></joint>
  <joint name="elbow" type="revolute"><parent link="upper"/><child link="fore"/><origin xyz="1 0 0"/>
    <axis xyz="0 0 1"/><limit lower="-3" upper="3" effort="1" velocity="1"/></joint>
  <joint name="wrist" type="fixed"><parent link="fore"/><child link="tip"/><origin xyz="0.5 0 0"/></joint>
</robot>
"""
SIZE = 32


def write_robot(folder: Path) -> Path:
    folder.mkdir(parents=True, exist_ok=True)
    (folder / "planar.urdf").write_text(URDF)
    spec = folder / "planar.yaml"
    spec.write_text("name: planar\nmodel: planar.urdf\ntips: [tip]\n")
    return spec


def overhead() -> Camera:
    K = np.array([[SIZE / 4, 0, (SIZE - 1) / 2], [0, SIZE / 4, (SIZE - 1) / 2], [0, 0, 1.0]])
    R = np.diag([1.0, -1.0, -1.0])
    return Camera.from_opencv(K, R, -R @ np.array([0, 0, 2.0]), SIZE, SIZE, name="top")


class ToyReach:
    name, tasks, camera_names, max_steps = "toy", ("reach", "fold"), ("top",), 30

    def __init__(self, spec: str):
        self.robot = spec
        self.action_space = ActionSpace(np.full(2, -3.0), np.full(2, 3.0), ("shoulder", "elbow"))
        self._chain = load_robot_spec(spec).chain()
        self.q = np.zeros(2)

    def reset(self, seed: int, task: str | None = None) -> Observation:
        self.task = check_task(task, self.tasks, self.name)
        rng = np.random.default_rng(seed)
        self.q = rng.uniform(-1, 1, size=2)
        self.goal = rng.uniform(-1, 1, size=2) if self.task == "reach" else np.array([0.0, 2.5])
        self.steps = 0
        return self._observe()

    def step(self, action) -> StepResult:
        target = self.action_space.check(action, self.name)
        self.q = self.q + np.clip(target - self.q, -0.2, 0.2)
        self.steps += 1
        success = bool(np.abs(self.q - self.goal).max() < 0.05)
        reward = -float(np.abs(self.q - self.goal).sum())
        return StepResult(self._observe(), reward, success or self.steps >= self.max_steps, success)

    def _observe(self) -> Observation:
        camera = overhead()
        points = render_chain(self._chain, torch.from_numpy(self.q), camera, n_points=40)
        image = np.zeros((SIZE, SIZE, 3), dtype=np.uint8)
        uv = points.pixels[points.visible].round().long().numpy()
        image[uv[:, 1], uv[:, 0]] = 255
        return Observation({"top": image}, {"top": camera}, self.q.copy(), f"{self.task} the goal", self.steps)

    def close(self) -> None:
        pass


class GoalExpert:
    """Sends the goal as the target, in chunks of three."""

    def __init__(self, env: ToyReach):
        self.env = env

    def reset(self, instruction: str) -> None:
        self.instruction = instruction

    def act(self, observation: Observation) -> np.ndarray:
        return np.repeat(self.env.goal[None], 3, axis=0)


class StepExpert:
    """One target per step, at most 0.1 rad from the current joints towards the goal: every action differs, so a
    policy that replays them at the wrong speed or in the wrong order sends other actions than these."""

    def __init__(self, env: ToyReach):
        self.env = env

    def reset(self, instruction: str) -> None:
        self.instruction = instruction

    def act(self, observation: Observation) -> np.ndarray:
        q = observation.joint_positions
        return (q + np.clip(self.env.goal - q, -0.1, 0.1))[None]


class StandStill:
    def reset(self, instruction: str) -> None:
        pass

    def act(self, observation: Observation) -> np.ndarray:
        return observation.joint_positions[None]


@dataclass(frozen=True)
class ToyOptions:
    """The toy's options: none (its robot is fixed when it is registered)."""


@dataclass(frozen=True)
class MakeToy:
    """A picklable factory, as the evaluator's worker processes need."""

    spec: str

    def __call__(self) -> ToyReach:
        return ToyReach(self.spec)


def register_toy(monkeypatch, folder: Path) -> Callable[..., ToyReach]:
    """The toy arm (its robot written into `folder`) as the registry's environment "toy" for one test; its
    make_env."""
    spec = str(write_robot(folder))
    module = types.ModuleType("toy_registry")
    module.make_env = lambda **options: MakeToy(spec)()
    module.ENVIRONMENT = registry.Environment("toy", module.make_env, GoalExpert, ToyOptions)
    monkeypatch.setitem(sys.modules, "toy_registry", module)
    monkeypatch.setitem(registry.ENVIRONMENTS, "toy", "toy_registry")
    return module.make_env


def toy_params(environment: dict, **sections) -> dict:
    """Complete parameters of the toy environment alone (`environment`: its entry's settings but `env`): one VKT
    run on the smoke model and its policy, `sections` over them."""
    return {
        "profile": "toy",
        "seed": 0,
        "environments": {"toy": {"env": "toy", **environment}},
        "samples": {"horizon": 4, "stride": 1},
        "model": {"preset": "smoke"},
        "pretrain": {"runs": {"vkt_toy": {"variant": "vkt", "envs": ["toy"]}}},
        "heads": {},
        "policies": {"vkt-toy": {"backbone": "vkt_toy", "env": "toy"}},
        **sections,
    }
