"""The scripted expert of the Calvin-protocol tasks as a `Policy`: it plans its subtask (`planner.plan`, from the
scene's state) when it first acts after `reset` and replays the plan a chunk of actions at a time."""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np

from vkt_core.interfaces import Observation
from vkt_envs.calvin.planner import plan

if TYPE_CHECKING:
    from vkt_envs.calvin.env import CalvinEnv


class CalvinExpert:
    """A `Policy` with privileged access: plans its subtask when it first acts after `reset`."""

    def __init__(self, env: CalvinEnv, chunk: int = 4):
        self.env, self.chunk = env, chunk
        self.plan: list[np.ndarray] | None = None

    def reset(self, instruction: str) -> None:
        self.instruction, self.plan = instruction, None

    def act(self, observation: Observation) -> np.ndarray:
        if self.plan is None:
            self.plan = plan(self.env.task, self.env.scene)
        if not self.plan:  # finished: hold the last pose
            return self._hold()
        chunk, self.plan = self.plan[: self.chunk], self.plan[self.chunk :]
        return np.stack(chunk)

    def _hold(self) -> np.ndarray:
        tcp, orientation = self.env.scene.tcp_pose()
        yaw = float(
            np.arctan2(
                2 * (orientation[3] * orientation[2] + orientation[0] * orientation[1]),
                1 - 2 * (orientation[1] ** 2 + orientation[2] ** 2),
            )
        )
        gripper = 1.0 if self.env.scene.snapshot().gripper > 0.03 else -1.0
        return np.array([[*tcp, np.pi, 0.0, yaw, gripper]])

    @property
    def remaining(self) -> int:
        return len(self.plan) if self.plan is not None else -1
