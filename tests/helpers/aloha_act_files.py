"""A tiny ALOHA ACT dataset as ACT records one: episode_<n>.hdf5 with qpos, qvel, action and top-camera images,
which MuJoCo renders from gym_aloha's MJCF at the episode's joints (set the way gym_aloha's sim sets them). The ALOHA
importer's tests (test_import_aloha_act.py) and the pipeline's import-and-train test (tests/pipeline) read it."""

from __future__ import annotations

from pathlib import Path

import h5py
import numpy as np
import pytest

from vkt_chain import load_robot_spec  # sets MUJOCO_GL (software rendering) before MuJoCo is imported

mujoco = pytest.importorskip("mujoco")
constants = pytest.importorskip("gym_aloha.constants")

HEIGHT, WIDTH = 480, 640  # ACT's image size
STEPS = 3


def act_qpos(rng) -> np.ndarray:
    """One 14-d ACT joint vector near the arms' home posture: per arm 6 joints + the normalised gripper."""
    arm = np.array([0.0, -0.6, 0.6, 0.0, 0.4, 0.0]) + rng.uniform(-0.3, 0.3, 6)
    other = np.array([0.0, -0.6, 0.6, 0.0, 0.4, 0.0]) + rng.uniform(-0.3, 0.3, 6)
    return np.concatenate([arm, [rng.uniform(0, 1)], other, [rng.uniform(0, 1)]])


def physics_qpos(qpos14: np.ndarray) -> np.ndarray:
    """The 16 robot joints in MJCF order, as gym_aloha's BimanualViperXTask drives them: fingers [pos, -pos]."""
    left = constants.unnormalize_puppet_gripper_position(qpos14[6])
    right = constants.unnormalize_puppet_gripper_position(qpos14[13])
    return np.concatenate([qpos14[:6], [left, -left], qpos14[7:13], [right, -right]])


def write_act_episodes(folder: Path) -> tuple[list[np.ndarray], list[np.ndarray], list[np.ndarray]]:
    """Two episodes in the existing folder `folder`; returns per episode (qpos, actions, robot masks)."""
    model = mujoco.MjModel.from_xml_path(str(load_robot_spec("aloha").model_path))
    model.vis.quality.shadowsize = 0
    data = mujoco.MjData(model)
    robot_bodies = {b for b in range(model.nbody) if model.body(model.body_rootid[b]).name.startswith("vx300s_")}
    rng = np.random.default_rng(1)
    qpos_all, actions_all, masks_all = [], [], []
    with mujoco.Renderer(model, HEIGHT, WIDTH) as renderer:
        for n in range(2):
            qpos = np.stack([act_qpos(rng) for _ in range(STEPS)])
            actions = qpos + rng.normal(scale=0.01, size=qpos.shape)
            images, masks = [], []
            for q in qpos:
                data.qpos[:16] = physics_qpos(q)
                mujoco.mj_forward(model, data)
                renderer.disable_segmentation_rendering()
                renderer.update_scene(data, camera="top")
                images.append(renderer.render())
                renderer.enable_segmentation_rendering()
                renderer.update_scene(data, camera="top")
                seg = renderer.render()
                geom_body = np.where(seg[..., 1] == mujoco.mjtObj.mjOBJ_GEOM, model.geom_bodyid[seg[..., 0]], -1)
                masks.append(np.isin(geom_body, list(robot_bodies)))
            with h5py.File(folder / f"episode_{n}.hdf5", "w") as f:
                f.attrs["sim"] = True
                f.create_dataset("observations/qpos", data=qpos)
                f.create_dataset("observations/qvel", data=np.zeros_like(qpos))
                f.create_dataset("observations/images/top", data=np.stack(images), chunks=(1, HEIGHT, WIDTH, 3))
                f.create_dataset("action", data=actions)
            qpos_all.append(qpos)
            actions_all.append(actions)
            masks_all.append(np.stack(masks))
    return qpos_all, actions_all, masks_all


REAL_CAMERAS = ("cam_high", "cam_low", "cam_left_wrist", "cam_right_wrist")


def write_real_robot_episode(path: Path, steps: int = 2) -> None:
    """An episode as ALOHA's real-robot recorder writes one: `sim` False, four cameras of its own, joint efforts."""
    with h5py.File(path, "w") as f:
        f.attrs["sim"] = False
        for name in ("qpos", "qvel", "effort"):
            f.create_dataset(f"observations/{name}", data=np.zeros((steps, 14)))
        for camera in REAL_CAMERAS:
            f.create_dataset(f"observations/images/{camera}", data=np.zeros((steps, 48, 64, 3), np.uint8))
        f.create_dataset("action", data=np.zeros((steps, 14)))
