"""ALOHA episodes in ACT's HDF5 format (`episode_<n>.hdf5`, as ACT's scripted and human sim data ship).

Per file: `/observations/qpos` (S, 14), `/observations/images/<cam>` (S, H, W, 3) uint8 (480 x 640 in ACT),
`/action` (S, 14); `/observations/qvel` is not needed, and the `sim` attribute, where present, must be true. The
14 numbers are, per arm (left first): waist, shoulder, elbow, forearm_roll, wrist_angle, wrist_rotate, and the
gripper normalised to [0, 1] (0 closed, 1 open). The action (the same layout, absolute joint targets) is stored
unchanged as the episode's actions.

Joints: vkt_chain's `aloha` robot (gym_aloha's MJCF) has 16: per arm the 6 above, then `left_finger` and
`right_finger`. ACT's sim (and gym_aloha's, `tasks/sim.py`) normalises the gripper from the *left_finger* joint
position alone, g = (pos - CLOSE) / (OPEN - CLOSE) with the puppet constants CLOSE = 0.01844 m, OPEN = 0.05800 m,
and drives the two fingers to [pos, -pos]. So pos = g * (OPEN - CLOSE) + CLOSE, left_finger = pos and
right_finger = -pos (not pos / 2: each finger joint is a slide of its own, left in [0.021, 0.057], right in
[-0.057, -0.021] in the MJCF). A real ALOHA's fingers follow the same puppet constants.

Cameras: the named cameras of the MJCF (`top` by default; `angle`, `left_pillar`, ... and the moving
`left_wrist`/`right_wrist`), placed by MuJoCo at each step's joint positions, at the image size of the file.
Extrinsics are in the MJCF's world frame, which is the robot model's root frame. This matches sim data recorded
in gym_aloha's or ACT's scene. A real ALOHA's recording (`sim` False; cameras cam_high, cam_low, cam_left_wrist,
cam_right_wrist, often JPEG-compressed) is refused, naming its cameras: its chains need calibrated cameras, which the
LeRobot importer takes (convert the episodes to a LeRobotDataset first).
"""

from __future__ import annotations

import re
from pathlib import Path

import h5py
import numpy as np

from vkt_chain import Camera, load_robot_spec
from vkt_data.episode import Episode
from vkt_data.importers.common import (
    SourceFormatError,
    check_shape,
    field,
    joint_matrix,
    render_episode_chain,
    write_episodes,
)

PUPPET_GRIPPER_POSITION_CLOSE = 0.01844  # metres, the left_finger slide at a closed gripper (ACT / gym_aloha)
PUPPET_GRIPPER_POSITION_OPEN = 0.05800
ARM_JOINTS = ("waist", "shoulder", "elbow", "forearm_roll", "wrist_angle", "wrist_rotate")
ARMS = ("vx300s_left", "vx300s_right")
_EPISODE = re.compile(r"episode_(\d+)\.hdf5")


def act_to_aloha_joints(qpos: np.ndarray) -> dict[str, np.ndarray]:
    """ACT's (S, 14) joint layout -> a column per joint of the `aloha` robot (16 joints)."""
    qpos = np.asarray(qpos, dtype=np.float64)
    if qpos.ndim != 2 or qpos.shape[1] != 14:
        raise ValueError(f"ACT joint positions must have shape (S, 14), got {qpos.shape}")
    columns: dict[str, np.ndarray] = {}
    for a, arm in enumerate(ARMS):
        block = qpos[:, 7 * a : 7 * a + 7]
        columns |= {f"{arm}/{joint}": block[:, j] for j, joint in enumerate(ARM_JOINTS)}
        span = PUPPET_GRIPPER_POSITION_OPEN - PUPPET_GRIPPER_POSITION_CLOSE
        finger = block[:, 6] * span + PUPPET_GRIPPER_POSITION_CLOSE
        columns[f"{arm}/left_finger"], columns[f"{arm}/right_finger"] = finger, -finger
    return columns


def import_aloha_act(
    source: str | Path,
    out_dir: str | Path,
    n_points: int = 100,
    cameras: tuple[str, ...] = ("top",),
    task: str | None = None,
    instruction: str | None = None,
    robot: str = "aloha",
    env: str = "aloha",
) -> int:
    """Import every `episode_<n>.hdf5` of the folder `source` (in order of n); returns episodes written (resumes).
    `task` defaults to the folder's name, `instruction` to the task's words."""
    import mujoco  # vkt_chain's forward kinematics already depends on it

    folder = Path(source)
    if not folder.is_dir():
        raise FileNotFoundError(f"ALOHA ACT folder not found: {folder}")
    files = sorted(
        (p for p in folder.iterdir() if _EPISODE.fullmatch(p.name)),
        key=lambda p: int(_EPISODE.fullmatch(p.name).group(1)),
    )
    if not files:
        raise FileNotFoundError(f"no episode_<n>.hdf5 files in {folder}")
    task = task or folder.name
    instruction = instruction or task.replace("_", " ")
    spec = load_robot_spec(robot)
    chain, model_robot = spec.chain(), spec.load_model()
    model = mujoco.MjModel.from_xml_path(str(spec.model_path))
    data = mujoco.MjData(model)
    qpos_address = [int(model.joint(name).qposadr[0]) for name in model_robot.joint_names]

    def load(i: int) -> Episode:
        path = files[i]
        with h5py.File(path, "r") as f:
            qpos = check_shape(field(f, "observations/qpos", path)[()], (None, 14), path, "observations/qpos")
            steps = len(qpos)
            action = check_shape(field(f, "action", path)[()], (steps, 14), path, "action")
            _check_cameras(f, cameras, path)
            images = {}
            for camera in cameras:
                frames = f[f"observations/images/{camera}"]
                if frames.ndim == 2:
                    raise SourceFormatError(
                        f"{path}: observations/images/{camera} holds compressed frames "
                        "(a real ALOHA recording); only uncompressed sim episodes are read"
                    )
                images[camera] = check_shape(
                    frames[()], (steps, None, None, 3), path, f"observations/images/{camera}"
                ).astype(np.uint8)
        sizes = {c: im.shape[1:3] for c, im in images.items()}
        if len(set(sizes.values())) > 1:
            raise SourceFormatError(f"{path}: cameras must share one image size, got (H, W) {sizes}")
        height, width = images[cameras[0]].shape[1:3]
        q = joint_matrix(model_robot, act_to_aloha_joints(qpos))
        views = []
        for s in range(steps):  # wrist cameras move with the arms
            data.qpos[qpos_address] = q[s]
            mujoco.mj_forward(model, data)
            views.append([Camera.from_mujoco(model, data, camera, width, height) for camera in cameras])
        arrays = render_episode_chain(chain, q, views, n_points)
        return Episode(
            env=env,
            robot=spec.name,
            task=task,
            instruction=instruction,
            camera_names=tuple(cameras),
            images=images,
            joint_positions=q,
            actions=action.astype(np.float32),
            metadata={"source": path.name},
            **vars(arrays),
        )

    return write_episodes(out_dir, [p.name for p in files], load, f"aloha_act {folder.name}")


def _check_cameras(f: h5py.File, cameras: tuple[str, ...], path: Path) -> None:
    """The file's cameras are the MJCF's, each in observations/images; a real robot's (sim: False) are not."""
    available = sorted(field(f, "observations/images", path))
    if not bool(f.attrs.get("sim", True)):
        raise SourceFormatError(
            f"{path}: a real-robot recording (sim: False) with cameras {available}; this importer places gym_aloha's "
            "MJCF cameras, which a real ALOHA's are not: convert it to a LeRobotDataset and import that with the "
            "lerobot format's cameras option, each camera's intrinsics and world_to_camera from your calibration"
        )
    missing = [camera for camera in cameras if camera not in available]
    if missing:
        raise SourceFormatError(f"{path}: no camera {missing} in observations/images; it has {available}")
