"""Calvin (Mees et al.): one split folder (`task_D_D/training`, `.../validation`) -> one Episode per annotated window.

Source layout (Calvin's released datasets):
    <split>/episode_XXXXXXX.npz           one frame each: rgb_static (200, 200, 3) uint8, robot_obs (15,),
                                          actions (7,), rel_actions (7,), scene_obs (24,), ...
    <split>/lang_annotations/auto_lang_ann.npy   a pickled dict {"info": {"indx": [(start, end), ...]},
                                          "language": {"ann": [...], "task": [...], "emb": ...}}
    <split>/.hydra/merged_config.yaml     (optional) the environment config the data was recorded with

`robot_obs` = tcp position (3), tcp euler angles (3), gripper opening width (1), the 7 arm joint angles, the
gripper action (1). `actions` = absolute tcp position (3), euler angles (3), gripper (+1 open, -1 close); the
importer stores these 7 absolute numbers as the episode's actions. A window (start, end) spans frames start..end,
end included (as Calvin's own loaders read it); it becomes one Episode whose instruction, task and single Segment
are the window's annotation.

Robot: the Panda (vkt_chain's `panda`): the arm joints are robot_obs[7:14], each finger joint is half the
opening width (Calvin's robot_obs[6] is the sum of the two finger joints). Calvin records with its own Panda URDF
with longer fingers (`panda_longer_finger.urdf`); the shipped `panda` spec has pybullet_data's standard fingers, so
the fingertip links come out short: give `CalvinDatasetConfig(robot=...)` a spec YAML of Calvin's URDF to match exactly.

Camera: Calvin's static camera is a PyBullet look-at camera. `CalvinStaticCamera`'s defaults are calvin_env's
`conf/cameras/cameras/static.yaml` at the 200 x 200 of the released data, and `CalvinDatasetConfig`'s base pose is
calvin_env's scene config (`robot_base_position` [-0.34, -0.46, 0.24], orientation (0, 0, 0)); all can be
overridden, and when the split has `.hydra/merged_config.yaml` its `cameras.static` and `robot.base_*` values
replace the config's (unless `use_hydra_config=False`). `config` may also be a dict of CalvinDatasetConfig's fields
(with `camera` a dict of CalvinStaticCamera's), as a params file gives it. Stored extrinsics are in the robot's
base frame (panda_link0), where forward kinematics lives: world_to_camera_in_base = world_to_camera @ world_from_base.
"""

from __future__ import annotations

import dataclasses
import logging
import re
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import yaml

from vkt_chain import Camera, load_robot_spec
from vkt_core.configs import config_from_mapping
from vkt_data.episode import Episode, Segment
from vkt_data.importers.common import (
    SourceFormatError,
    camera_in_base,
    check_shape,
    field,
    joint_matrix,
    reading,
    render_episode_chain,
    require_file,
    write_episodes,
)

log = logging.getLogger(__name__)

CAMERA = "static"
ARM_JOINTS = tuple(f"panda_joint{i}" for i in range(1, 8))
FINGER_JOINTS = ("panda_finger_joint1", "panda_finger_joint2")


@dataclass(frozen=True)
class CalvinStaticCamera:
    """computeViewMatrix(look_from, look_at, up_vector) and computeProjectionMatrixFOV(fov, 1, near, far)."""

    look_from: tuple[float, float, float] = (2.871459009488717, -2.166602199425597, 2.555159848480571)
    look_at: tuple[float, float, float] = (-0.026242351159453392, -0.0302329882979393, 0.3920000493526459)
    up_vector: tuple[float, float, float] = (0.4041403970338857, 0.22629790978217404, 0.8862616969685161)
    fov: float = 10.0  # vertical field of view, degrees
    near: float = 0.01
    far: float = 10.0
    width: int = 200
    height: int = 200
    tiny_renderer: bool = False  # images from ER_TINY_RENDERER sit half a pixel off OpenGL's (see Camera)

    def camera(self) -> Camera:
        """The camera in Calvin's world frame (OpenCV axes)."""
        try:
            import pybullet
        except ImportError as err:  # pybullet ships with vkt_chain[sim]
            raise ImportError("the Calvin importer needs pybullet for Calvin's camera matrices") from err
        view = pybullet.computeViewMatrix(list(self.look_from), list(self.look_at), list(self.up_vector))
        projection = pybullet.computeProjectionMatrixFOV(self.fov, self.width / self.height, self.near, self.far)
        return Camera.from_pybullet(view, projection, self.width, self.height, CAMERA, self.tiny_renderer)


@dataclass(frozen=True)
class CalvinDatasetConfig:
    camera: CalvinStaticCamera = CalvinStaticCamera()
    base_position: tuple[float, float, float] = (-0.34, -0.46, 0.24)  # panda_link0 in Calvin's world
    base_orientation: tuple[float, float, float] = (0.0, 0.0, 0.0)  # PyBullet euler angles (roll, pitch, yaw)
    robot: str = "panda"  # a vkt_chain robot name or spec YAML path
    lang_folder: str = "lang_annotations"
    use_hydra_config: bool = True  # read camera and base pose from <split>/.hydra/merged_config.yaml if present
    env: str = "calvin"

    def world_from_base(self) -> np.ndarray:
        import pybullet

        T = np.eye(4)
        quaternion = pybullet.getQuaternionFromEuler(list(self.base_orientation))
        T[:3, :3] = np.asarray(pybullet.getMatrixFromQuaternion(quaternion)).reshape(3, 3)
        T[:3, 3] = self.base_position
        return T


def import_calvin_dataset(
    source: str | Path, out_dir: str | Path, n_points: int = 100, config: CalvinDatasetConfig | Mapping | None = None
) -> int:
    """Import one Calvin split folder into `out_dir`; returns the number of episodes written (resumes)."""
    ids, load = calvin_episodes(source, n_points, config)
    return write_episodes(out_dir, ids, load, f"calvin {Path(source).name}")


def calvin_episodes(
    source: str | Path, n_points: int = 100, config: CalvinDatasetConfig | Mapping | None = None
) -> tuple[list[str], Callable[[int], Episode]]:
    """The episodes of one Calvin split folder: their ids (one per annotated window, in the annotations' order)
    and a function that reads episode i."""
    split = Path(source)
    config = with_hydra_config(split, calvin_dataset_config(config))
    windows, annotations, tasks = read_language(split / config.lang_folder / "auto_lang_ann.npy")
    spec = load_robot_spec(config.robot)
    chain, robot = spec.chain(), spec.load_model()
    camera = camera_in_base(config.camera.camera(), config.world_from_base())
    ids = [f"{split.name}/episode_{start:07d}-{end:07d}" for start, end in windows]

    def load(i: int) -> Episode:
        start, end = windows[i]
        frames = [read_frame(split / f"episode_{k:07d}.npz", config.camera) for k in range(start, end + 1)]
        robot_obs = np.stack([f["robot_obs"] for f in frames])
        width = robot_obs[:, 6]
        columns = dict(zip(ARM_JOINTS, robot_obs[:, 7:14].T, strict=True))
        columns |= {finger: width / 2 for finger in FINGER_JOINTS}
        q = joint_matrix(robot, columns)
        arrays = render_episode_chain(chain, q, [[camera]] * len(q), n_points)
        return Episode(
            env=config.env,
            robot=spec.name,
            task=tasks[i],
            instruction=annotations[i],
            camera_names=(CAMERA,),
            images={CAMERA: np.stack([f["rgb_static"] for f in frames])},
            joint_positions=q,
            actions=np.stack([f["actions"] for f in frames]).astype(np.float32),
            segments=(Segment(0, len(q), annotations[i], tasks[i]),),
            metadata={"source": ids[i], "first_frame": start, "last_frame": end},
            **vars(arrays),
        )

    return ids, load


def calvin_dataset_config(config: CalvinDatasetConfig | Mapping | None) -> CalvinDatasetConfig:
    """A CalvinDatasetConfig from itself, None (the defaults) or a mapping of its fields (as a params file gives it;
    `camera` a mapping of CalvinStaticCamera's): a wrong field is named by its path (`config.base_positon`)."""
    if config is None or isinstance(config, CalvinDatasetConfig):
        return config or CalvinDatasetConfig()
    return config_from_mapping(CalvinDatasetConfig, dict(config) if isinstance(config, Mapping) else config, "config")


def read_language(path: Path) -> tuple[list[tuple[int, int]], list[str], list[str]]:
    """The annotated windows (start, end), their instructions and task names."""
    require_file(path, "Calvin language annotations")
    with reading(path, "pickled annotation dict"):
        data = np.load(path, allow_pickle=True).item()
    info, language = field(data, "info", path), field(data, "language", path)
    windows = [(int(a), int(b)) for a, b in check_shape(field(info, "indx", path), (None, 2), path, "info.indx")]
    annotations = [str(a) for a in field(language, "ann", path)]
    tasks = [str(t) for t in field(language, "task", path)]
    if not len(windows) == len(annotations) == len(tasks):
        raise SourceFormatError(
            f"{path}: {len(windows)} windows in info.indx but {len(annotations)} language.ann "
            f"and {len(tasks)} language.task entries"
        )
    for start, end in windows:
        if end < start:
            raise SourceFormatError(f"{path}: window ({start}, {end}) ends before it starts")
    return windows, annotations, tasks


def read_frame(path: Path, camera: CalvinStaticCamera) -> dict[str, np.ndarray]:
    require_file(path, "Calvin frame")
    with reading(path, "Calvin frame (npz)"), np.load(path) as frame:
        return {
            "rgb_static": check_shape(
                field(frame, "rgb_static", path), (camera.height, camera.width, 3), path, "rgb_static"
            ).astype(np.uint8),
            "robot_obs": check_shape(field(frame, "robot_obs", path), (15,), path, "robot_obs"),
            "actions": check_shape(field(frame, "actions", path), (7,), path, "actions"),
        }


# --- the environment config the data was recorded with --------------------------------------------------------
_CAMERA_KEYS = {
    "look_from": "look_from",
    "look_at": "look_at",
    "up_vector": "up_vector",
    "fov": "fov",
    "nearval": "near",
    "farval": "far",
    "width": "width",
    "height": "height",
}
_REFERENCE = re.compile(r"\$\{([\w.]+)\}")


def with_hydra_config(split: Path, config: CalvinDatasetConfig) -> CalvinDatasetConfig:
    """`config` with the static camera and robot base pose of `<split>/.hydra/merged_config.yaml`, if present."""
    path = split / ".hydra" / "merged_config.yaml"
    if not config.use_hydra_config or not path.is_file():
        return config
    try:
        raw = yaml.safe_load(path.read_text())
    except yaml.YAMLError as err:
        raise SourceFormatError(f"{path}: not valid YAML: {err}") from err
    static = _lookup(raw, "cameras.static", path) or {}
    camera = {ours: _resolve(raw, static[theirs], path) for theirs, ours in _CAMERA_KEYS.items() if theirs in static}
    for key in ("look_from", "look_at", "up_vector"):
        if key in camera:
            camera[key] = tuple(float(x) for x in camera[key])
    robot = _lookup(raw, "robot", path) or {}
    base = {
        key: tuple(float(x) for x in _resolve(raw, robot[key], path))
        for key in ("base_position", "base_orientation")
        if key in robot
    }
    log.info("calvin: camera %s and robot base %s from %s", sorted(camera), sorted(base), path)
    return dataclasses.replace(config, camera=dataclasses.replace(config.camera, **camera), **base)


def _lookup(raw: Any, dotted: str, path: Path) -> Any:
    node = raw
    for key in dotted.split("."):
        if not isinstance(node, dict):
            raise SourceFormatError(f"{path}: {dotted!r} is not a mapping of fields")
        node = node.get(key)
        if node is None:
            return None
    return node


def _resolve(raw: Any, value: Any, path: Path) -> Any:
    """A whole-value OmegaConf reference `${a.b}` replaced by what it points to."""
    if isinstance(value, str) and (match := _REFERENCE.fullmatch(value.strip())):
        target = _lookup(raw, match.group(1), path)
        if target is None:
            raise SourceFormatError(f"{path}: reference {value!r} points to nothing")
        return _resolve(raw, target, path)
    return value
