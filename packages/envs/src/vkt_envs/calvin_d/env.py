"""The real CALVIN environment: calvin_env's `PlayTableSimEnv`, built as CALVIN's evaluation builds it, behind our
`Env` interface.

With `dataset` (a task_D_D split folder) the environment is calvin_env's `get_env(split)`: the split's
`.hydra/merged_config.yaml` instantiated, the environment the data was recorded in. Without one it is composed from
calvin_env's own configuration (`conf/config_data_collection.yaml`, scene calvin_scene_D, robot
panda_longer_finger, the static and gripper cameras), as its recorder composes it. EGL is off unless `egl` is set,
so it renders with PyBullet's CPU renderer anywhere.

An action is CALVIN's absolute action: the TCP position (3) and Euler angles (3) in the world frame and the gripper
(> 0 open, else closed), the 7 numbers of the dataset's `actions`, applied as calvin_env's `cartesian_abs`. A
subtask is judged by calvin_env's task oracle (`conf/tasks/new_playtable_tasks.yaml`) between the state at its
start and the current one, as CALVIN's rollout does; it ends on success or after `max_steps` (360) actions.
Joint positions follow the `calvin_panda` spec (its arm and finger joints), and the cameras are placed in the
robot's base frame, where the spec's forward kinematics lives.
"""

from __future__ import annotations

import contextlib
import io
from pathlib import Path

import numpy as np

from vkt_chain import Camera, load_robot_spec
from vkt_core.interfaces import ActionSpace, Observation, StepResult, check_task
from vkt_data.importers.common import camera_in_base
from vkt_envs.calvin_d.config import CalvinDConfig
from vkt_envs.calvin_d.sequences import TASK_NAMES, initial_conditions, initial_scene, next_states

ROBOT = "vkt_envs:calvin_d/calvin_panda.yaml"
ACTION_NAMES = ("x", "y", "z", "roll", "pitch", "yaw", "gripper")
ACTION_LOW = np.array([-1.0, -1.0, 0.0, -2 * np.pi, -2 * np.pi, -2 * np.pi, -1.0])
ACTION_HIGH = np.array([1.0, 1.0, 1.5, 2 * np.pi, 2 * np.pi, 2 * np.pi, 1.0])
INSTALL = "pip install -e <a clone of calvin_env> into the environment (docs/calvin.md)"


def require_calvin_env():
    """The calvin_env package, or a ValueError (a setting asks for what is not installed) saying how to install it."""
    try:
        import calvin_env
    except ImportError as err:
        raise ValueError(f"environment calvin_d needs calvin_env, which is not installed: {INSTALL}") from err
    return calvin_env


def play_table_config(config: CalvinDConfig):
    """calvin_env's configuration of the environment (its `env` node instantiates PlayTableSimEnv): the split's
    merged_config.yaml, else composed from calvin_env's own configuration as its recorder composes it; the cameras
    `config` names, headless, EGL as `config` says."""
    calvin_env = require_calvin_env()
    from hydra import compose, initialize_config_dir
    from hydra.core.global_hydra import GlobalHydra
    from omegaconf import OmegaConf, open_dict

    if config.dataset is not None:
        merged = Path(config.dataset) / ".hydra" / "merged_config.yaml"
        if not merged.is_file():
            raise ValueError(f"calvin_d: dataset {config.dataset}: no .hydra/merged_config.yaml (a CALVIN split?)")
        cfg = OmegaConf.load(merged)
    else:
        GlobalHydra.instance().clear()
        with initialize_config_dir(config_dir=str(calvin_conf(calvin_env)), version_base=None):
            cfg = compose("config_data_collection", overrides=["cameras=static_and_gripper", "use_vr=false"])
    with open_dict(cfg):
        for name in [c for c in cfg.cameras if c not in config.cameras]:
            del cfg.cameras[name]
        missing = [c for c in config.cameras if c not in cfg.cameras]
        if missing:
            raise ValueError(f"calvin_d: the configuration has no cameras {missing}; it has {list(cfg.cameras)}")
        cfg.env.use_egl = config.egl
        cfg.env.show_gui, cfg.env.use_vr, cfg.env.use_scene_info = False, False, True
    return cfg


def calvin_conf(calvin_env) -> Path:
    """calvin_env's configuration folder (conf/ beside the package, in its repository)."""
    return Path(calvin_env.__file__).resolve().parents[1] / "conf"


def build_play_table(config: CalvinDConfig):
    """calvin_env's environment and its task oracle, as CALVIN's evaluation builds them."""
    import hydra
    from omegaconf import OmegaConf

    cfg = play_table_config(config)
    with contextlib.redirect_stdout(io.StringIO()):  # calvin_env prints on connecting
        env = hydra.utils.instantiate(cfg.env)
    oracle = hydra.utils.instantiate(
        OmegaConf.load(calvin_conf(require_calvin_env()) / "tasks" / "new_playtable_tasks.yaml")
    )
    return env, oracle


def read_phrasings(path: str | None) -> dict[str, str]:
    """Task -> CALVIN's validation phrasing (the first of each task's list, as CALVIN's rollout takes it); without
    the file, the task's name in words."""
    if path is None:
        return {task: task.replace("_", " ") for task in TASK_NAMES}
    from omegaconf import OmegaConf

    if not Path(path).is_file():
        raise ValueError(f"calvin_d: annotations {path}: no such file (CALVIN's new_playtable_validation.yaml)")
    raw = OmegaConf.to_container(OmegaConf.load(path))
    missing = [task for task in TASK_NAMES if not raw.get(task)]
    if missing:
        raise ValueError(f"calvin_d: {path} has no phrasings for {missing}")
    return {task: str(raw[task][0]) for task in TASK_NAMES}


class CalvinDEnv:
    name = "calvin_d"
    robot = ROBOT
    tasks = TASK_NAMES

    def __init__(self, config: CalvinDConfig | None = None):
        self.config = config or CalvinDConfig()
        self.camera_names = self.config.cameras
        self.action_space = ActionSpace(ACTION_LOW, ACTION_HIGH, ACTION_NAMES)
        self.max_steps = self.config.max_steps
        self.phrasings = read_phrasings(self.config.annotations)
        self.play_table, self.oracle = build_play_table(self.config)
        self.joints = self._joint_indices()
        self.task = check_task(self.config.task, self.tasks, self.name)
        self.instruction, self.steps, self.start_info = "", 0, None
        self.conditions = initial_conditions()

    def _joint_indices(self) -> list[int]:
        p, robot = self.play_table.p, self.play_table.robot
        index = {}
        for i in range(p.getNumJoints(robot.robot_uid, physicsClientId=self.play_table.cid)):
            index[p.getJointInfo(robot.robot_uid, i, physicsClientId=self.play_table.cid)[1].decode()] = i
        names = load_robot_spec(ROBOT).load_model().joint_names
        return [index[name] for name in names]

    def reset(self, seed: int, task: str | None = None, condition: dict | None = None) -> Observation:
        """CALVIN's evaluation start for `condition` (a symbolic initial condition, `sequences.initial_conditions`):
        the robot in its initial posture, the scene from `sequences.initial_scene`. Without one, a condition drawn
        with `seed` among CALVIN's initial conditions from which `task` is possible."""
        task = check_task(task if task is not None else self.config.task, self.tasks, self.name)
        if condition is None:
            candidates = [c for c in self.conditions if next_states(c, task)]
            if not candidates:
                raise ValueError(f"calvin_d: no evaluation start allows {task}")
            condition = candidates[np.random.default_rng(seed).integers(len(candidates))]
        self.play_table.reset(robot_obs=None, scene_obs=initial_scene(condition))
        return self.begin(task)

    def begin(self, task: str, instruction: str | None = None) -> Observation:
        """Start subtask `task` from the current state: the oracle's start is taken now (CALVIN's `start_info`)."""
        self.task = check_task(task, self.tasks, self.name)
        self.instruction = instruction or self.phrasings[self.task]
        self.steps = 0
        self.start_info = self.play_table.get_info()
        return self._observe(self.play_table.get_obs())

    def step(self, action: np.ndarray) -> StepResult:
        if self.start_info is None:
            raise RuntimeError("calvin_d: call reset(seed) before step()")
        action = self.action_space.check(action, self.name)
        command = np.concatenate([action[:6], [1.0 if action[6] > 0 else -1.0]])
        obs, _, _, info = self.play_table.step({"action": command, "type": "cartesian_abs"})
        self.steps += 1
        success = self.solved(info)
        done = success or self.steps >= self.max_steps
        return StepResult(self._observe(obs), float(success), done, success, {"task": self.task})

    def solved(self, info: dict | None = None) -> bool:
        """calvin_env's oracle: is the current subtask done between its start and `info` (default: now)?"""
        info = info if info is not None else self.play_table.get_info()
        return bool(self.oracle.get_task_info_for_set(self.start_info, info, {self.task}))

    def joint_positions(self) -> np.ndarray:
        p, table = self.play_table.p, self.play_table
        states = p.getJointStates(table.robot.robot_uid, self.joints, physicsClientId=table.cid)
        return np.array([s[0] for s in states])

    def cameras(self) -> dict[str, Camera]:
        """Each rendered camera as it stood at the last render, in the robot's base frame."""
        p, table = self.play_table.p, self.play_table
        robot, client = table.robot.robot_uid, table.cid
        # PyBullet's base pose is that of the base's inertial frame (panda_link0's centre of mass, 5 cm above the
        # link frame): the link frame is that pose less the inertial frame's offset in the link
        world_from_inertial = _pose(p, *p.getBasePositionAndOrientation(robot, physicsClientId=client))
        base_from_inertial = _pose(p, *p.getDynamicsInfo(robot, -1, physicsClientId=client)[3:5])
        world_from_base = world_from_inertial @ np.linalg.inv(base_from_inertial)
        out = {}
        for camera in table.cameras:
            view = getattr(camera, "viewMatrix", None) or camera.view_matrix
            projection = getattr(camera, "projectionMatrix", None) or camera.projection_matrix
            placed = Camera.from_pybullet(
                view, projection, camera.width, camera.height, camera.name, not self.config.egl
            )
            out[camera.name] = camera_in_base(placed, world_from_base)
        return out

    def _observe(self, obs: dict) -> Observation:
        images = {name: np.ascontiguousarray(obs["rgb_obs"][f"rgb_{name}"]) for name in self.camera_names}
        return Observation(images, self.cameras(), self.joint_positions(), self.instruction, self.steps)

    def close(self) -> None:
        with contextlib.redirect_stdout(io.StringIO()):
            self.play_table.close()
        self.play_table.cid = -1  # closed: calvin_env's own __del__ would disconnect it again


def _pose(p, position, orientation) -> np.ndarray:
    """The 4x4 transform of a PyBullet position and quaternion (x, y, z, w)."""
    pose = np.eye(4)
    pose[:3, :3] = np.asarray(p.getMatrixFromQuaternion(orientation)).reshape(3, 3)
    pose[:3, 3] = position
    return pose
