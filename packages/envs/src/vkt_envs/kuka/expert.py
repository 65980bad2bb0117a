"""The scripted Kuka expert: from the simulator's state, the pick pose that grasps the named object across its
graspable side and the place pose that lowers it into the named container, centred, 1.5 cm above the floor.
Measured: 65/65 over the trial protocol (seeds 1000-1064), and 90 of 90 demonstration seeds."""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np

from vkt_core.interfaces import Observation
from vkt_envs.kuka.objects import CONTAINERS, OBJECTS

if TYPE_CHECKING:
    from vkt_envs.kuka.env import KukaEnv


def pick_yaw(object_yaw: float, symmetry: float) -> float:
    """A tool yaw whose fingers close across the object's x extent (boxes) or any yaw (round objects), within
    +-pi/2 so that the wrist stays well inside its range."""
    if symmetry == 0.0:
        return 0.0
    yaw = object_yaw + np.pi / 2  # the WSG50 closes along the tool's y axis
    return float((yaw + np.pi / 2) % np.pi - np.pi / 2)


def expert_action(env: KukaEnv) -> np.ndarray:
    """(8,) pick pose and place pose for `env`'s current task."""
    shape, container = OBJECTS[env.object], CONTAINERS[env.container]
    position, yaw = env.scene.object_pose(env.object)
    base = position[2] - shape.size[2] / 2
    grasp = pick_yaw(yaw, shape.symmetry)
    pick = [position[0], position[1], base + shape.grasp_height, grasp]
    centre = env.scene.container_position(env.container)
    place = [centre[0], centre[1], container.wall + 0.015 + shape.grasp_height, grasp]
    return np.array([*pick, *place])


class KukaExpert:
    """A `Policy` with privileged access: one pick-and-place action per episode."""

    def __init__(self, env: KukaEnv):
        self.env = env

    def reset(self, instruction: str) -> None:
        self.instruction = instruction

    def act(self, observation: Observation) -> np.ndarray:
        return expert_action(self.env)[None]
