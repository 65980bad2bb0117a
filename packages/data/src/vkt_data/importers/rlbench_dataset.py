"""RLBench demonstrations (James et al.), as RLBench's dataset generator saves them, one folder per episode.

Source layout: `<root>/<task>/variation<k>/episodes/episode<n>/` (or `<task>/all_variations/episodes/...`) with
    low_dim_obs.pkl            a pickled rlbench.demo.Demo: a list of rlbench.backend.observation.Observation
    <cam>_rgb/<i>.png          the frame of step i for each camera (front, left_shoulder, right_shoulder, ...)
    variation_descriptions.pkl a pickled list of instructions, in the episode folder or its variation folder
Each Observation carries joint_positions (7,), gripper_open (float), gripper_pose (7: x, y, z and the quaternion
x, y, z, w of the gripper tip in the world), gripper_joint_positions (2,), and a `misc` dict with
`<cam>_camera_extrinsics` (4x4 camera-to-world) and `<cam>_camera_intrinsics` (3x3) for each camera and step.
RLBench need not be installed: the pickle is read with stand-ins for its classes (a restricted unpickler that
accepts only RLBench's classes, numpy arrays and plain Python containers).

Cameras: world_to_camera = inverse(extrinsics) and pixel = K @ x_cam / z, as RLBench's point-cloud code reads
them. PyRep writes negative focal lengths (its sensor's x and y axes point left and up in the image); such a
camera is turned half a turn about its optical axis, which gives the same pixels with positive focal lengths in
OpenCV axes.

Robot base: forward kinematics is in the Panda's base frame (panda_link0), RLBench's poses are in its world.
`base_pose` (4x4 world_from_base) sets it; by default it is estimated for each episode by fitting a rigid
transform (Kabsch) from the forward-kinematics positions of the gripper point, the mean of `ee_frames` (the
fingertip midpoint, the Panda's tool centre 10.34 cm beyond the flange), to gripper_pose's positions over all
steps. Only positions are used, so the fit does not depend on how RLBench orients its tip frame; it needs a
demonstration whose gripper does not move along a single line, and fails, naming the residual, if the points do
not fit a rigid motion. Stored extrinsics are in the base frame: world_to_camera @ world_from_base.

Actions: gripper_pose (7) and gripper_open (1), the absolute end-effector target the paper's RLBench head
predicts. Task: the `<task>` folder's name; instruction: the first variation description, else the task's words.
"""

from __future__ import annotations

import json
import pickle
import re
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import torch

from vkt_chain import Camera, load_robot_spec
from vkt_core.configs import config_from_mapping
from vkt_data.episode import Episode
from vkt_data.importers.common import (
    SourceFormatError,
    camera_in_base,
    check_shape,
    field,
    joint_matrix,
    read_rgb,
    render_episode_chain,
    require_file,
    write_episodes,
)

LOW_DIM = "low_dim_obs.pkl"
DESCRIPTIONS = "variation_descriptions.pkl"
ARM_JOINTS = tuple(f"panda_joint{i}" for i in range(1, 8))
FINGER_JOINTS = ("panda_finger_joint1", "panda_finger_joint2")
_VARIATION = re.compile(r"variation(\d+)")
_EPISODE = re.compile(r"episode\d+")  # RLBench's episode folders: episode0, episode1, ...


@dataclass(frozen=True)
class RLBenchDatasetConfig:
    cameras: tuple[str, ...] = ("front", "left_shoulder", "right_shoulder")  # the paper's three views
    base_pose: Any = None  # 4x4 world_from_base of panda_link0; None: estimated per episode from gripper_pose
    ee_frames: tuple[str, ...] = ("panda_leftfinger_tip", "panda_rightfinger_tip")  # their mean ~ gripper_pose
    fit_tolerance: float = 0.02  # metres (rms) the estimated base may leave between FK and gripper_pose
    robot: str = "panda"
    env: str = "rlbench"


def import_rlbench_dataset(
    source: str | Path, out_dir: str | Path, n_points: int = 100, config: RLBenchDatasetConfig | Mapping | None = None
) -> int:
    """Import every episode folder (holding low_dim_obs.pkl) below `source`; returns episodes written (resumes)."""
    root = Path(source)
    config = rlbench_dataset_config(config)
    if not root.is_dir():
        raise FileNotFoundError(f"RLBench folder not found: {root}")
    folders = sorted(episode_folders(root, config.cameras), key=lambda p: _natural(p.relative_to(root)))
    if not folders:
        raise FileNotFoundError(f"no {LOW_DIM} below {root}")
    if missing := [folder for folder in folders if not (folder / LOW_DIM).is_file()]:
        raise SourceFormatError(
            f"{missing[0]}: an episode folder without {LOW_DIM}, its observations ({len(missing)} of "
            f"{len(folders)} episode folders lack it); restore it, or move the folder out of {root}"
        )
    spec = load_robot_spec(config.robot)
    chain, robot = spec.chain(), spec.load_model()
    ids = [root.name if p == root else p.relative_to(root).as_posix() for p in folders]

    def load(i: int) -> Episode:
        folder = folders[i]
        steps = read_demo(folder / LOW_DIM)
        fields = _step_fields(steps, folder / LOW_DIM)
        columns = dict(zip(ARM_JOINTS, fields["joint_positions"].T, strict=True))
        columns |= dict(zip(FINGER_JOINTS, fields["gripper_joint_positions"].T, strict=True))
        q = joint_matrix(robot, columns)
        if config.base_pose is not None:
            base_pose = check_shape(config.base_pose, (4, 4), "RLBenchDatasetConfig", "base_pose")
            world_from_base = base_pose.astype(np.float64)
        else:
            world_from_base = estimate_base_pose(robot, q, fields["gripper_pose"][:, :3], config, folder)
        images = {
            c: np.stack([read_rgb(folder / f"{c}_rgb" / f"{s}.png") for s in range(len(q))]) for c in config.cameras
        }
        sizes = {c: im.shape[1:3] for c, im in images.items()}
        if len(set(sizes.values())) > 1:
            raise SourceFormatError(f"{folder}: cameras must share one image size, got (H, W) {sizes}")
        height, width = images[config.cameras[0]].shape[1:3]
        views = [
            [
                camera_in_base(step_camera(step, c, width, height, folder / LOW_DIM), world_from_base)
                for c in config.cameras
            ]
            for step in steps
        ]
        task, variation, descriptions = describe(folder)
        arrays = render_episode_chain(chain, q, views, n_points)
        actions = np.concatenate([fields["gripper_pose"], fields["gripper_open"][:, None]], axis=1)
        return Episode(
            env=config.env,
            robot=spec.name,
            task=task,
            instruction=descriptions[0] if descriptions else task.replace("_", " "),
            camera_names=tuple(config.cameras),
            images=images,
            joint_positions=q,
            actions=actions.astype(np.float32),
            metadata={
                "source": ids[i],
                "variation": variation,
                "descriptions": json.dumps(descriptions),
                "world_from_base": json.dumps(world_from_base.tolist()),
            },
            **vars(arrays),
        )

    return write_episodes(out_dir, ids, load, f"rlbench {root.name}")


def episode_folders(root: Path, cameras: Sequence[str]) -> set[Path]:
    """The episode folders below `root`: those holding low_dim_obs.pkl, named episode<n>, or holding a camera's
    <cam>_rgb folder."""
    folders = {p.parent for p in root.rglob(LOW_DIM)}
    folders |= {p for p in root.rglob("episode*") if p.is_dir() and _EPISODE.fullmatch(p.name)}
    return folders | {p.parent for c in cameras for p in root.rglob(f"{c}_rgb") if p.is_dir()}


def rlbench_dataset_config(config: RLBenchDatasetConfig | Mapping | None) -> RLBenchDatasetConfig:
    """An RLBenchDatasetConfig from itself, None (the defaults) or a mapping of its fields (as a params file gives
    it): a wrong field is named by its path (`config.camera`)."""
    if config is None or isinstance(config, RLBenchDatasetConfig):
        return config or RLBenchDatasetConfig()
    return config_from_mapping(RLBenchDatasetConfig, dict(config) if isinstance(config, Mapping) else config, "config")


# --- reading the pickles without RLBench ----------------------------------------------------------------------
class RLBenchRecord:
    """A stand-in for an RLBench class (Demo, Observation): holds the pickled attributes."""

    def __setstate__(self, state: Any) -> None:
        if isinstance(state, tuple) and len(state) == 2:  # (__dict__, __slots__ values)
            state = {**(state[0] or {}), **(state[1] or {})}
        self.__dict__.update(state or {})


_SAFE = {
    "builtins": {
        "list",
        "dict",
        "tuple",
        "set",
        "frozenset",
        "int",
        "float",
        "complex",
        "bool",
        "str",
        "bytes",
        "bytearray",
        "slice",
        "range",
        "object",
    },
    "collections": {"OrderedDict", "defaultdict"},
    "copyreg": {"_reconstructor"},
    "_codecs": {"encode"},
    "numpy": {"ndarray", "dtype"},
    "numpy.core.multiarray": {"_reconstruct", "scalar"},
    "numpy._core.multiarray": {"_reconstruct", "scalar"},
}


class _RLBenchUnpickler(pickle.Unpickler):
    def __init__(self, file, path: Path):
        super().__init__(file)
        self.path = path

    def find_class(self, module: str, name: str) -> Any:
        if module == "rlbench" or module.startswith("rlbench."):
            return type(name, (RLBenchRecord,), {"__module__": module})
        if name in _SAFE.get(module, ()) or module == "numpy.dtypes":
            return super().find_class(module, name)
        raise SourceFormatError(f"{self.path}: refers to {module}.{name}, which an RLBench pickle should not hold")


def unpickle(path: Path) -> Any:
    require_file(path, "RLBench pickle")
    with open(path, "rb") as f:
        try:
            return _RLBenchUnpickler(f, path).load()
        except (pickle.UnpicklingError, EOFError, AttributeError, ImportError) as err:
            raise SourceFormatError(f"{path}: not a readable pickle: {err}") from err


def read_demo(path: Path) -> list[Any]:
    """The observations of low_dim_obs.pkl (a Demo, or a plain list of observations)."""
    demo = unpickle(path)
    steps = getattr(demo, "_observations", demo)
    if not isinstance(steps, list | tuple) or not steps:
        raise SourceFormatError(f"{path}: expected a Demo holding a non-empty list of observations")
    return list(steps)


def _step_fields(steps: Sequence[Any], path: Path) -> dict[str, np.ndarray]:
    shapes = {"joint_positions": (7,), "gripper_joint_positions": (2,), "gripper_pose": (7,), "gripper_open": ()}
    out = {}
    for key, shape in shapes.items():
        values = []
        for s, step in enumerate(steps):
            if getattr(step, key, None) is None:
                raise SourceFormatError(f"{path}: observation {s} has no {key!r}")
            values.append(check_shape(np.asarray(getattr(step, key), dtype=np.float64), shape, path, f"[{s}].{key}"))
        out[key] = np.stack(values)
    return out


def step_camera(step: Any, camera: str, width: int, height: int, path: Path) -> Camera:
    """One camera of one observation, in RLBench's world frame (OpenCV axes, positive focal lengths)."""
    misc = getattr(step, "misc", None)
    if not isinstance(misc, dict):
        raise SourceFormatError(f"{path}: an observation has no 'misc' dict of camera parameters")
    key = f"{camera}_camera_extrinsics"
    camera_to_world = check_shape(field(misc, key, path), (4, 4), path, f"misc[{key!r}]").astype(np.float64)
    key = f"{camera}_camera_intrinsics"
    K = check_shape(field(misc, key, path), (3, 3), path, f"misc[{key!r}]").astype(np.float64)
    world_to_camera = np.linalg.inv(camera_to_world)
    flip = np.diag([np.sign(K[0, 0]), np.sign(K[1, 1]), 1.0])
    if np.linalg.det(flip) < 0:
        raise SourceFormatError(f"{path}: misc[{key!r}] has focal lengths of opposite signs (a mirrored camera)")
    return Camera.from_opencv(
        K @ flip, flip @ world_to_camera[:3, :3], flip @ world_to_camera[:3, 3], width, height, name=camera
    )


def estimate_base_pose(
    robot, q: np.ndarray, tip_world: np.ndarray, config: RLBenchDatasetConfig, folder: Path
) -> np.ndarray:
    """world_from_base (4x4) fitting FK gripper points (mean of ee_frames) onto gripper_pose positions."""
    tip_base = robot.frame_positions(torch.as_tensor(q), list(config.ee_frames)).mean(-2).numpy()  # (S, 3)
    centre_base, centre_world = tip_base.mean(0), tip_world.mean(0)
    A, B = tip_base - centre_base, tip_world - centre_world
    spread = np.linalg.svd(A, compute_uv=False) / np.sqrt(len(A))
    if len(A) < 3 or spread[1] < 1e-3:
        raise SourceFormatError(
            f"{folder}: the gripper moves along a line at most, so the robot's base pose cannot be estimated "
            "from this demonstration; pass RLBenchDatasetConfig(base_pose=...)"
        )
    U, _, Vt = np.linalg.svd(A.T @ B)
    D = np.diag([1.0, 1.0, np.sign(np.linalg.det(Vt.T @ U.T))])
    R = Vt.T @ D @ U.T
    T = np.eye(4)
    T[:3, :3], T[:3, 3] = R, centre_world - R @ centre_base
    rms = float(np.sqrt(np.mean(np.sum((tip_base @ R.T + T[:3, 3] - tip_world) ** 2, axis=-1))))
    if rms > config.fit_tolerance:
        raise SourceFormatError(
            f"{folder}: gripper_pose does not follow the forward kinematics of {list(config.ee_frames)} "
            f"(rms {rms:.3f} m after the best base pose); check ee_frames or pass RLBenchDatasetConfig(base_pose=...)"
        )
    return T


def describe(folder: Path) -> tuple[str, int, list[str]]:
    """(task, variation, descriptions) of an episode folder from RLBench's folder structure."""
    episodes, variation_dir = folder.parent, folder.parent.parent
    structured = episodes.name == "episodes" and (
        _VARIATION.fullmatch(variation_dir.name) or variation_dir.name == "all_variations"
    )
    task = variation_dir.parent.name if structured else folder.parent.name
    match = _VARIATION.fullmatch(variation_dir.name) if structured else None
    variation = int(match.group(1)) if match else -1
    if (folder / "variation_number.pkl").is_file():
        variation = int(unpickle(folder / "variation_number.pkl"))
    descriptions: list[str] = []
    for candidate in (folder / DESCRIPTIONS, variation_dir / DESCRIPTIONS if structured else None):
        if candidate is not None and candidate.is_file():
            loaded = unpickle(candidate)
            if not isinstance(loaded, list | tuple):
                raise SourceFormatError(f"{candidate}: expected a list of instructions, got {type(loaded).__name__}")
            descriptions = [str(d) for d in loaded]
            break
    return task, variation, descriptions


def _natural(path: Path) -> list:
    """Sort key: episode2 before episode10."""
    return [int(part) if part.isdigit() else part for part in re.split(r"(\d+)", path.as_posix())]
