"""ALOHA sim cube transfer in joint space: gym-aloha's `AlohaTransferCube-v0`, rendering only what is asked for.

The physics, the action and the reward are gym-aloha's: its MJCF (`bimanual_viperx_transfer_cube.xml`) in
dm_control, 14 absolute joint targets per step (6 arm joints and a normalised gripper opening, 0 closed and 1 open,
per arm) held for one 50 Hz control step (10 physics steps), the cube placed by `gym_aloha.utils.sample_box_pose
(seed)` exactly as gym-aloha's `reset(seed)` places it, and `TransferCubeTask.get_reward` (1 right gripper touches
the cube, 2 lifted, 3 left gripper touches, 4 transferred: left touches and the cube is off the table). Success is
reward 4; like gym-aloha (and LeRobot's evaluation of it) the episode ends there unless `terminate_on_success` is
off, and otherwise after `max_steps` (400, as ACT and LeRobot run it).

What differs: gym-aloha's step renders three 640x480 images with shadows (about 3 steps/s in software rendering);
this one renders only `cameras` (top by default) at `width` x `height`, shadows off. Cameras are MuJoCo's world
frame, which is the root frame of vkt_chain's `aloha` robot model, and the joint positions are its 16 joints.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from vkt_chain import load_robot_spec
from vkt_core.interfaces import ActionSpace, Observation, StepResult, check_cameras, check_task
from vkt_envs.mujoco_rendering import CameraRenderer, RobotParts

CAMERAS = ("top", "angle", "left_pillar", "right_pillar", "front_close")  # fixed in the world (front_close turns)
ROBOT_BODIES = ("vx300s_left", "vx300s_right")
SUCCESS_REWARD = 4
INSTRUCTIONS = (
    "pick up the cube with the right arm and hand it over to the left arm",
    "transfer the red cube from the right gripper to the left gripper",
    "grasp the cube with the right arm, then pass it to the left arm",
)


@dataclass(frozen=True)
class AlohaConfig:
    cameras: tuple[str, ...] = ("top",)  # the paper's ALOHA setup has one camera, the top one
    width: int = 160  # gym-aloha renders 640x480; a quarter keeps its 4:3 at CPU cost
    height: int = 120
    max_steps: int = 400  # ACT's and LeRobot's episode length
    terminate_on_success: bool = True  # gym-aloha terminates at reward 4; off: run max_steps, success if ever 4
    antialias: bool = False  # 4x multisampling, about 5x slower in software rendering
    instructions: tuple[str, ...] = INSTRUCTIONS  # one is drawn per episode from the seed

    def __post_init__(self) -> None:
        cameras = (self.cameras,) if isinstance(self.cameras, str) else tuple(self.cameras)
        object.__setattr__(self, "cameras", check_cameras(cameras, CAMERAS, "AlohaConfig.cameras"))
        object.__setattr__(self, "instructions", tuple(self.instructions))
        for name in ("width", "height", "max_steps"):
            if not isinstance(getattr(self, name), int) or getattr(self, name) < 1:
                raise ValueError(f"AlohaConfig.{name} must be a positive integer, got {getattr(self, name)!r}")
        if not self.instructions or not all(isinstance(s, str) and s for s in self.instructions):
            raise ValueError(f"AlohaConfig.instructions must be non-empty strings, got {self.instructions!r}")


class AlohaTransferCube:
    """The `Env` interface over gym-aloha's joint-space cube transfer (see the module docstring)."""

    name = "aloha"
    robot = "aloha"  # vkt_chain's spec: gym-aloha's bimanual_viperx_transfer_cube.xml
    tasks = ("transfer_cube",)

    def __init__(self, config: AlohaConfig | None = None):
        from dm_control import mujoco as dm_mujoco
        from gym_aloha.constants import ACTIONS, ASSETS_DIR, DT
        from gym_aloha.tasks.sim import TransferCubeTask

        self.config = config or AlohaConfig()
        self.camera_names = self.config.cameras
        self.max_steps = self.config.max_steps
        self.physics = dm_mujoco.Physics.from_xml_path(str(ASSETS_DIR / "bimanual_viperx_transfer_cube.xml"))
        self._task = TransferCubeTask()
        self._sub_steps = round(DT / self.physics.model.opt.timestep)
        model = self.model
        ranges = {model.joint(model.actuator_trnid[i, 0]).name: model.actuator_ctrlrange[i] for i in range(model.nu)}
        limits = []
        for side in ("left", "right"):
            arm = ("waist", "shoulder", "elbow", "forearm_roll", "wrist_angle", "wrist_rotate")
            limits += [ranges[f"vx300s_{side}/{joint}"] for joint in arm] + [np.array([0.0, 1.0])]  # + gripper
        low, high = np.stack(limits).T
        self.action_space = ActionSpace(low, high, tuple(ACTIONS))
        joints = load_robot_spec(self.robot).load_model().joint_names
        self._qpos = np.array([model.joint(j).qposadr[0] for j in joints])
        box = model.joint("red_box_joint").qposadr[0]
        self._box = slice(box, box + 7)
        self.robot_parts = RobotParts.below(model, ROBOT_BODIES)
        self.renderer = CameraRenderer(
            model, {c: c for c in self.camera_names}, self.config.width, self.config.height, self.config.antialias
        )
        self.task = self.tasks[0]
        self._steps, self._max_reward, self._instruction = 0, 0.0, self.config.instructions[0]

    # MuJoCo's own structures, for experts, tests and tools that look inside
    @property
    def model(self):
        return self.physics.model.ptr

    @property
    def data(self):
        return self.physics.data.ptr

    @property
    def cube_pose(self) -> np.ndarray:
        """(7,) the cube's free joint: position and quaternion (w, x, y, z)."""
        return self.physics.data.qpos[self._box].copy()

    def reset(self, seed: int, task: str | None = None) -> Observation:
        from gym_aloha.constants import START_ARM_POSE
        from gym_aloha.utils import sample_box_pose

        self.task = check_task(task, self.tasks, self.name)
        self.physics.reset()
        with self.physics.reset_context():  # as TransferCubeTask.initialize_episode, without gym-aloha's global
            self.physics.data.qpos[:16] = START_ARM_POSE
            self.physics.data.ctrl[:] = START_ARM_POSE
            self.physics.data.qpos[self._box] = sample_box_pose(seed)
        instructions = self.config.instructions
        self._instruction = instructions[int(np.random.default_rng(seed).integers(len(instructions)))]
        self._steps, self._max_reward = 0, 0.0
        return self._observe()

    def step(self, action: np.ndarray) -> StepResult:
        action = self.action_space.check(action, self.name)
        self._task.before_step(action, self.physics)  # gripper opening -> both finger targets
        self.physics.step(self._sub_steps)
        self._steps += 1
        reward = float(self._task.get_reward(self.physics))
        self._max_reward = max(self._max_reward, reward)
        if self.config.terminate_on_success:
            success = reward == SUCCESS_REWARD
            done = success or self._steps >= self.max_steps
        else:
            success = self._max_reward == SUCCESS_REWARD
            done = self._steps >= self.max_steps
        return StepResult(self._observe(), reward, done, success, {"max_reward": self._max_reward})

    def _observe(self) -> Observation:
        return Observation(
            images=self.renderer.images(self.data),
            cameras=self.renderer.placed_cameras(self.data),
            joint_positions=self.physics.data.qpos[self._qpos].copy(),
            instruction=self._instruction,
            step=self._steps,
        )

    def close(self) -> None:
        self.renderer.close()
