"""Meta-World v3 under the RLBench protocol: 17 tasks, three fixed views (front, left, right), language, success.

Each task is Meta-World's goal-observable v3 environment with its object and goal positions drawn from the
episode's seed (Meta-World's `seeded_rand_vec`: `env.seed(seed)` then `reset()`), so seed i is the same scene in
every process. What a learner acts with (`MetaWorldConfig.actions`):
- "delta" (the default): Meta-World's own action `(dx, dy, dz, gripper)` in [-1, 1], the end-effector's motion
  this step in units of `action_scale` (1 cm; Meta-World clips each axis to [-1, 1] and the hand to the task's box)
  and the gripper effort (-1 open, 1 closed);
- "target": an absolute end-effector target `(x, y, z, gripper)` in metres in MuJoCo's world frame (the Sawyer's
  root frame); a step converts it into the delta (target - mocap position) / action_scale.
The expert moves at most 1 cm per step, so consecutive absolute targets differ by 2-5 mm: a learner predicting
targets to within 1 cm (the BCT of the push control reached 0.6-1.1 cm on its own training frames) gets the
direction of every step wrong, while the same error on a delta is a fraction of the step. Measured on the push
control: absolute targets 10% (BCT) and 5% (VKT) success; see docs/results.md, positive controls. Success is the
environment's own `info["success"]`; the episode ends there (as RLBench's does) unless `terminate_on_success` is
off, or after `max_steps`.

Cameras: Meta-World's corner cameras look at the scene from odd angles (and upside down), so three of them
(corner, corner2, corner4) are moved to play RLBench's front, left-shoulder and right-shoulder views (the Sawyer
faces +y; its left is -x); corner3 and topview stay where Meta-World put them. Only the requested cameras are
rendered, shadows and multisampling off. Every task's MJCF includes the same `xyz_base.xml`, the Sawyer of
vkt_chain's `sawyer` spec (`sawyer_reach_v3.xml`), so the chain of every task is that spec's.
"""

from __future__ import annotations

import logging
from dataclasses import dataclass

import numpy as np

from vkt_chain import load_robot_spec
from vkt_core.interfaces import ActionSpace, Observation, StepResult, check_cameras, check_task
from vkt_envs.metaworld.tasks import SUITE, TASKS
from vkt_envs.mujoco_rendering import CameraRenderer, RobotParts

log = logging.getLogger(__name__)


@dataclass(frozen=True)
class CameraPlacement:
    eye: tuple[float, float, float]  # metres, world frame
    target: tuple[float, float, float]  # the point at the image centre
    fovy: float  # degrees
    replaces: str  # the Meta-World camera moved into this place


RIG = {  # the paper's RLBench views, each seeing the arm and the table
    "front": CameraPlacement((0.0, 1.5, 0.85), (0.0, 0.55, 0.2), 60.0, "corner"),
    "left": CameraPlacement((-0.85, 0.3, 0.9), (0.05, 0.72, 0.1), 60.0, "corner2"),
    "right": CameraPlacement((0.85, 0.3, 0.9), (-0.05, 0.72, 0.1), 60.0, "corner4"),
}
CAMERAS = (*RIG, "corner3", "topview")
ROBOT_BODIES = ("base",)  # the Sawyer: pedestal, arm and gripper
MAX_PATH_LENGTH = 500  # Meta-World refuses to step further
ACTIONS = ("delta", "target")


@dataclass(frozen=True)
class MetaWorldConfig:
    cameras: tuple[str, ...] = ("front", "left", "right")  # the paper's three RLBench views
    width: int = 128
    height: int = 128
    max_steps: int = 300  # the slowest expert (peg-insert-side) needs up to about 250 steps
    terminate_on_success: bool = True  # RLBench ends an episode at success; off: run max_steps, success if ever
    antialias: bool = False  # 4x multisampling, about 5x slower in software rendering
    actions: str = "delta"  # "delta": Meta-World's per-step motion; "target": absolute end-effector targets

    def __post_init__(self) -> None:
        cameras = (self.cameras,) if isinstance(self.cameras, str) else tuple(self.cameras)
        object.__setattr__(self, "cameras", check_cameras(cameras, CAMERAS, "MetaWorldConfig.cameras"))
        for name in ("width", "height", "max_steps"):
            if not isinstance(getattr(self, name), int) or getattr(self, name) < 1:
                raise ValueError(f"MetaWorldConfig.{name} must be a positive integer, got {getattr(self, name)!r}")
        if self.actions not in ACTIONS:
            raise ValueError(f"MetaWorldConfig.actions must be one of {ACTIONS}, got {self.actions!r}")
        if self.max_steps > MAX_PATH_LENGTH:
            raise ValueError(f"MetaWorldConfig.max_steps must be at most {MAX_PATH_LENGTH}, got {self.max_steps}")


def look_at(eye, target) -> np.ndarray:
    """The quaternion of a MuJoCo camera (looking along its -z, y up) at `eye` looking at `target`."""
    import mujoco

    forward = np.subtract(target, eye, dtype=np.float64)
    forward /= np.linalg.norm(forward)
    right = np.cross(forward, [0.0, 0.0, 1.0])
    right /= np.linalg.norm(right)
    up = np.cross(right, forward)
    quat = np.zeros(4)
    mujoco.mju_mat2Quat(quat, np.stack([right, up, -forward], axis=1).reshape(-1))
    return quat


class TaskScene:
    """One task's Meta-World environment, its cameras moved into the rig, and its renderer."""

    def __init__(self, task: str, config: MetaWorldConfig, joints: tuple[str, ...]):
        from metaworld.env_dict import ALL_V3_ENVIRONMENTS_GOAL_OBSERVABLE

        self.sim = ALL_V3_ENVIRONMENTS_GOAL_OBSERVABLE[f"{task}-v3-goal-observable"](seed=0)  # keeps np.random
        self.sim.seeded_rand_vec = True  # object and goal positions from sim.np_random, which seed() sets
        self.sim._freeze_rand_vec = False
        model = self.sim.model
        for placement in RIG.values():
            camera = model.camera(placement.replaces).id
            model.cam_pos[camera] = placement.eye
            model.cam_quat[camera] = look_at(placement.eye, placement.target)
            model.cam_fovy[camera] = placement.fovy
        names = {c: RIG[c].replaces if c in RIG else c for c in config.cameras}
        self.renderer = CameraRenderer(model, names, config.width, config.height, config.antialias)
        self.qpos = np.array([model.joint(j).qposadr[0] for j in joints])
        self.robot_parts = RobotParts.below(model, ROBOT_BODIES)

    def close(self) -> None:
        self.renderer.close()
        self.sim.close()


class MetaWorldSuite:
    """The `Env` interface over the 17-task suite (see the module docstring); `reset(seed, task)` picks the task."""

    name = "metaworld"
    robot = "sawyer"  # vkt_chain's spec: Meta-World's sawyer_reach_v3.xml (the xyz_base.xml every task includes)
    tasks = tuple(task.name for task in SUITE)

    def __init__(self, config: MetaWorldConfig | None = None):
        self.config = config or MetaWorldConfig()
        self.camera_names = self.config.cameras
        self.max_steps = self.config.max_steps
        if self.config.actions == "delta":
            self.action_space = ActionSpace(-np.ones(4), np.ones(4), ("dx", "dy", "dz", "gripper"))
        else:
            hand = (np.array([-0.525, 0.348, -0.0525]), np.array([0.525, 1.025, 0.7]))  # Meta-World's _HAND_SPACE
            low, high = np.append(hand[0], -1.0), np.append(hand[1], 1.0)
            self.action_space = ActionSpace(low, high, ("x", "y", "z", "gripper"))
        self._joints = load_robot_spec(self.robot).load_model().joint_names
        self._scenes: dict[str, TaskScene] = {}
        self.task = self.tasks[0]  # the task of the last reset (the first task, as for every Env, by default)
        self._raw: np.ndarray | None = None
        self._steps, self._ever_succeeded, self._instruction = 0, False, ""

    def scene(self, task: str | None = None) -> TaskScene:
        """The task's scene, built on first use (each task has its own MJCF, physics and renderer)."""
        task = check_task(task or self.task, self.tasks, self.name)
        if task not in self._scenes:
            log.debug("metaworld: building the scene of %s", task)
            self._scenes[task] = TaskScene(task, self.config, self._joints)
        return self._scenes[task]

    @property
    def sim(self):
        """The current task's Meta-World environment (for experts and tools that look inside)."""
        return self.scene().sim

    @property
    def model(self):
        return self.sim.model

    @property
    def data(self):
        return self.sim.data

    @property
    def robot_parts(self) -> RobotParts:
        return self.scene().robot_parts

    @property
    def renderer(self) -> CameraRenderer:
        return self.scene().renderer

    @property
    def metaworld_observation(self) -> np.ndarray:
        """Meta-World's own 39-d state observation of the current step (what its scripted policies read)."""
        if self._raw is None:
            raise RuntimeError("metaworld: reset() the environment before reading its observation")
        return self._raw

    def reset(self, seed: int, task: str | None = None) -> Observation:
        self.task = check_task(task, self.tasks, self.name)
        sim = self.sim
        sim.seed(int(seed))
        self._raw, _ = sim.reset()
        phrasings = TASKS[self.task].instructions
        self._instruction = phrasings[int(np.random.default_rng(seed).integers(len(phrasings)))]
        self._steps, self._ever_succeeded = 0, False
        return self._observe()

    def target_to_delta(self, target: np.ndarray) -> np.ndarray:
        """Meta-World's action (dx, dy, dz, gripper) that moves the mocap towards an absolute target."""
        delta = (np.asarray(target[:3], dtype=np.float64) - self.data.mocap_pos[0]) / self.sim.action_scale
        return np.append(delta, target[3])

    def delta_to_target(self, delta: np.ndarray) -> np.ndarray:
        """The absolute target (x, y, z, gripper) that a Meta-World delta action moves the mocap to."""
        step = np.clip(np.asarray(delta[:3], dtype=np.float64), -1.0, 1.0) * self.sim.action_scale
        return np.append(self.data.mocap_pos[0] + step, np.clip(delta[3], -1.0, 1.0))

    def step(self, action: np.ndarray) -> StepResult:
        if self._raw is None:
            raise RuntimeError("metaworld: reset() the environment before stepping it")
        action = self.action_space.check(action, self.name)
        delta = action if self.config.actions == "delta" else self.target_to_delta(action)
        self._raw, reward, _, _, info = self.sim.step(delta.astype(np.float32))
        self._steps += 1
        succeeded = bool(info["success"])
        self._ever_succeeded |= succeeded
        if self.config.terminate_on_success:
            done = succeeded or self._steps >= self.max_steps
        else:
            succeeded, done = self._ever_succeeded, self._steps >= self.max_steps
        return StepResult(self._observe(), float(reward), done, succeeded, {"task": self.task})

    def _observe(self) -> Observation:
        scene = self.scene()
        return Observation(
            images=scene.renderer.images(self.data),
            cameras=scene.renderer.placed_cameras(self.data),
            joint_positions=self.data.qpos[scene.qpos].copy(),
            instruction=self._instruction,
            step=self._steps,
        )

    def close(self) -> None:
        for scene in self._scenes.values():
            scene.close()
        self._scenes.clear()
