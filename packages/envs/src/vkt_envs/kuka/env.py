"""The Kuka pick-and-place environment: one action is a pick pose and a place pose; the motion between them is
planned here (top-down approach, grasp, lift, carry, lower, release, retreat) and executed by inverse
kinematics, as the paper's real robot does with MoveIt.

Action (8,): pick x, y, z, yaw, place x, y, z, yaw, in the robot's base frame (metres, radians); z is the tool
centre's height, between the finger pads, when the gripper closes (pick) or opens (place). An episode is one
action: it ends after it, successful when the named object lies inside the named container.
With `record_frames`, `StepResult.info["frames"]` holds observations along the motion (for demonstrations).
"""

from __future__ import annotations

import numpy as np

from vkt_core.interfaces import ActionSpace, Observation, StepResult, check_task
from vkt_envs.kuka import objects as kuka_objects
from vkt_envs.kuka.config import KukaConfig
from vkt_envs.kuka.scene import HOME, KukaScene, draw_layout, robot_spec_path

ACTION_NAMES = ("pick_x", "pick_y", "pick_z", "pick_yaw", "place_x", "place_y", "place_z", "place_yaw")
ACTION_LOW = np.array([0.2, -0.7, 0.0, -2 * np.pi, 0.2, -0.7, 0.0, -2 * np.pi])
ACTION_HIGH = np.array([0.9, 0.7, 0.4, 2 * np.pi, 0.9, 0.7, 0.4, 2 * np.pi])
CLEARANCE = 0.12  # approach and retreat heights above the pick and place poses
FAST, SLOW, TURN = 0.015, 0.006, 0.08  # metres / radians per motion step


def motion(start: np.ndarray, action: np.ndarray) -> list[tuple[np.ndarray, bool]]:
    """(x, y, z, yaw) targets with the gripper open/closed, one per motion step, from `start` through the pick
    and the place of `action` back home."""
    pick, place = action[:4], action[4:]
    carry = max(pick[2], place[2]) + CLEARANCE + 0.08
    waypoints = [  # (pose, gripper open, metres per step), or (None, gripper open, steps to hold the pose)
        ((*pick[:2], max(pick[2] + CLEARANCE, 0.25), pick[3]), True, FAST),
        ((*pick[:3], pick[3]), True, SLOW),
        (None, False, 12),  # close, for 12 steps
        ((*pick[:2], carry, pick[3]), False, SLOW),
        ((*place[:2], carry, place[3]), False, FAST),
        ((*place[:3], place[3]), False, SLOW),
        (None, True, 10),
        ((*place[:2], place[2] + CLEARANCE, place[3]), True, SLOW),
        ((*HOME, place[3]), True, FAST),
        (None, True, 20),  # let things settle
    ]
    steps, pose = [], np.asarray(start, dtype=np.float64)
    for target, gripper_open, speed in waypoints:
        if target is None:
            steps += [(pose.copy(), gripper_open)] * speed
            continue
        target = np.asarray(target, dtype=np.float64)
        count = max(
            1, int(np.ceil(max(np.linalg.norm(target[:3] - pose[:3]) / speed, abs(target[3] - pose[3]) / TURN)))
        )
        for k in range(1, count + 1):
            steps.append((pose + (target - pose) * k / count, gripper_open))
        pose = target
    return steps


class KukaEnv:
    name = "kuka"
    tasks = kuka_objects.TASKS
    camera_names = (KukaScene.camera_name,)
    max_steps = 1  # one pick-and-place action per episode

    def __init__(self, config: KukaConfig | None = None):
        self.config = config or KukaConfig()
        self.robot = robot_spec_path()  # the iiwa + WSG50 spec shipped in this package
        self.action_space = ActionSpace(ACTION_LOW, ACTION_HIGH, ACTION_NAMES)
        self.scene = KukaScene(self.config)
        self.task = check_task(self.config.task, self.tasks, self.name)
        self.object, self.container = kuka_objects.parse_task(self.task)
        self.instruction = kuka_objects.instruction(self.object, self.container)
        self.layout = None

    def reset(self, seed: int, task: str | None = None) -> Observation:
        """A random layout for `seed` (both containers, the task's object and `distractors` others)."""
        self.task = check_task(task if task is not None else self.config.task, self.tasks, self.name)
        self.object, self.container = kuka_objects.parse_task(self.task)
        self.instruction = kuka_objects.instruction(self.object, self.container)
        self.layout = draw_layout(seed, self.object, self.config.distractors)
        self.scene.reset(self.layout)
        self.steps = 0
        return self._observe()

    def step(self, action: np.ndarray) -> StepResult:
        if self.layout is None:
            raise RuntimeError("kuka: call reset(seed) before step()")
        action = self.action_space.check(action, self.name)
        start = np.array([*self.scene.tcp(), self.scene.tcp_yaw()])
        frames = []
        for k, (pose, gripper_open) in enumerate(motion(start, action)):
            if self.config.record_frames and k % self.config.frame_every == 0:
                frames.append(self._observe())
            self.scene.command(pose, gripper_open)
        self.steps += 1
        success = self.scene.inside(self.object, self.container)
        info = {"task": self.task, "frames": frames} if self.config.record_frames else {"task": self.task}
        return StepResult(self._observe(), float(success), True, success, info)

    def _observe(self) -> Observation:
        return self.scene.observe(self.instruction, self.steps)

    def close(self) -> None:
        self.scene.close()
