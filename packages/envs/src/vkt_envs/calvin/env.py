"""The Calvin-protocol environment: `Env` for one subtask at a time, and `begin` for the next one of a chain.

An action is an absolute end-effector pose in the robot's base frame (x, y, z in metres; roll, pitch, yaw in
radians, PyBullet's Euler convention) plus a binary gripper command (> 0 open, <= 0 close), applied at 30 Hz.
A subtask succeeds when the oracle sees its task between the state at its start and the current one; it ends
on success or after `max_steps` (360) actions.

Instructions: by default a subtask is worded with its task's held-out phrasing, as an evaluation is
(`CalvinConfig.instructions`); the chain evaluator always uses held-out phrasings and play data always training
annotations, whatever the config, by passing them to `reset` / `begin`.
"""

from __future__ import annotations

import logging

import numpy as np

from vkt_core.interfaces import ActionSpace, Observation, StepResult, check_task
from vkt_envs.calvin import layout
from vkt_envs.calvin.config import CalvinConfig
from vkt_envs.calvin.oracle import succeeded
from vkt_envs.calvin.planner import plan
from vkt_envs.calvin.scene import CalvinScene, SceneState
from vkt_envs.calvin.symbolic import feasible_start, from_scene, infeasible
from vkt_envs.calvin.tasks import TASK_NAMES, TASKS, Task

log = logging.getLogger(__name__)

ACTION_NAMES = ("x", "y", "z", "roll", "pitch", "yaw", "gripper")
ACTION_LOW = np.array([-0.1, -0.7, -0.25, -2 * np.pi, -2 * np.pi, -2 * np.pi, -1.0])
ACTION_HIGH = np.array([0.9, 0.7, 0.8, 2 * np.pi, 2 * np.pi, 2 * np.pi, 1.0])


class CalvinEnv:
    name = "calvin"
    robot = "panda"  # pybullet_data's panda.urdf, loaded at the origin: the chain's frame is the world's
    tasks = TASK_NAMES
    camera_names = (CalvinScene.camera_name,)

    def __init__(self, config: CalvinConfig | None = None):
        self.config = config or CalvinConfig()
        self.action_space = ActionSpace(ACTION_LOW, ACTION_HIGH, ACTION_NAMES)
        self.max_steps = self.config.max_steps
        self.scene = CalvinScene(self.config)
        self.task: Task = TASKS[check_task(self.config.task, self.tasks, self.name)]
        self.instruction = self._phrasings(self.task)[0]
        self.steps = 0
        self.start: SceneState | None = None

    def reset(self, seed: int, task: str | None = None, instruction: str | None = None) -> Observation:
        """The seeded start (`layout.initial_state(seed)`), adjusted when `task` is infeasible from it: the
        fixture flipped, blocks re-drawn, or a block lifted (and stacked) first by the scripted expert.
        `instruction`: one of the task's phrasings (default: from `config.instructions`, as `config.annotation`
        picks)."""
        task = check_task(task if task is not None else self.config.task, self.tasks, self.name)
        start, setup = feasible_start(layout.initial_state(seed), TASKS[task], seed)
        self.scene.reset(start)
        for name in setup:
            self.begin(name)
            for action in plan(self.task, self.scene):
                self.scene.command(action[:6], gripper_open=action[6] > 0)
            if not succeeded(self.task, self.start, self.scene.snapshot()):
                raise RuntimeError(f"calvin: seed {seed}: setting up {task} failed at its step {name}")
        if instruction is None and self.config.annotation == "seeded":
            phrasings = self._phrasings(TASKS[task])
            instruction = phrasings[seed % len(phrasings)]
        return self.begin(task, instruction)

    def begin(self, task: str | None, instruction: str | None = None) -> Observation:
        """Start subtask `task` from the current state (no reset): the oracle's start state is taken now.
        `instruction`: one of the task's phrasings, training or held-out (default: the first of those
        `config.instructions` names; held-out ones unless configured otherwise, as Calvin evaluates with one)."""
        self.task = TASKS[check_task(task, self.tasks, self.name)]
        if instruction is not None and instruction not in self.task.phrasings:
            raise ValueError(
                f"calvin: {instruction!r} is not an annotation of {self.task.name}; "
                f"expected one of {list(self.task.phrasings)}"
            )
        self.instruction = instruction or self._phrasings(self.task)[0]
        self.steps = 0
        self.start = self.scene.snapshot()
        return self._observe()

    def _phrasings(self, task: Task) -> tuple[str, ...]:
        return task.held_out if self.config.instructions == "held_out" else task.annotations

    def infeasible(self, task: str) -> str | None:
        """Why `task` cannot be done from the current state (the chain sampler's preconditions), or None."""
        task = check_task(task, self.tasks, self.name)
        return infeasible(TASKS[task], from_scene(self.scene.snapshot()))

    def step(self, action: np.ndarray) -> StepResult:
        if self.start is None:
            raise RuntimeError("calvin: call reset(seed) before step()")
        action = self.action_space.check(action, self.name)
        self.scene.command(action[:6], gripper_open=action[6] > 0)
        self.steps += 1
        now = self.scene.snapshot()
        success = succeeded(self.task, self.start, now)
        done = success or self.steps >= self.max_steps
        return StepResult(self._observe(), float(success), done, success, {"task": self.task.name})

    def _observe(self) -> Observation:
        return self.scene.observe(self.instruction, self.steps)

    def close(self) -> None:
        self.scene.close()
