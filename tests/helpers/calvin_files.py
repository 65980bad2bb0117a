"""A Calvin training split in Calvin's own layout: npz frames and lang_annotations/auto_lang_ann.npy, the images
rendered by PyBullet with Calvin's static camera and robot base. The Calvin importer's tests
(test_import_calvin.py) and the pipeline's import-and-train test (tests/pipeline) read it."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from vkt_chain import Camera, load_robot_spec

pybullet = pytest.importorskip("pybullet")

# calvin_env conf/cameras/cameras/static.yaml and conf/scene/calvin_scene_D.yaml, written out independently here
LOOK_FROM = [2.871459009488717, -2.166602199425597, 2.555159848480571]
LOOK_AT = [-0.026242351159453392, -0.0302329882979393, 0.3920000493526459]
UP = [0.4041403970338857, 0.22629790978217404, 0.8862616969685161]
BASE = np.array([-0.34, -0.46, 0.24])
SIZE = 200
FIRST = 100  # Calvin frame ids do not start at 0
WINDOWS = [(FIRST, FIRST + 3), (FIRST + 4, FIRST + 7)]  # end included
CALVIN_HOME = np.array([-1.21779206, 1.03987646, 2.11978261, -2.34205014, -0.87015947, 1.64119353, 0.55344866])


def calvin_camera() -> Camera:
    view = pybullet.computeViewMatrix(LOOK_FROM, LOOK_AT, UP)
    projection = pybullet.computeProjectionMatrixFOV(10, 1.0, 0.01, 10)
    return Camera.from_pybullet(view, projection, SIZE, SIZE, tiny_renderer=True), view, projection


def write_calvin_split(split: Path) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """8 frames and 2 annotated windows in the folder `split`; returns (robot_obs, actions, robot masks)."""
    (split / "lang_annotations").mkdir(parents=True)
    rng = np.random.default_rng(0)
    client = pybullet.connect(pybullet.DIRECT)
    spec = load_robot_spec("panda")
    robot = pybullet.loadURDF(
        str(spec.model_path), basePosition=BASE.tolist(), useFixedBase=True, physicsClientId=client
    )
    joints = {
        pybullet.getJointInfo(robot, j, physicsClientId=client)[1].decode(): j
        for j in range(pybullet.getNumJoints(robot, physicsClientId=client))
    }
    _, view, projection = calvin_camera()
    robot_obs, actions, masks = [], [], []
    for k in range(8):
        q = CALVIN_HOME + rng.uniform(-0.25, 0.25, 7)
        width = rng.uniform(0.0, 0.08)
        for i, angle in enumerate(q):
            pybullet.resetJointState(robot, joints[f"panda_joint{i + 1}"], angle, physicsClientId=client)
        for finger in ("panda_finger_joint1", "panda_finger_joint2"):
            pybullet.resetJointState(robot, joints[finger], width / 2, physicsClientId=client)
        _, _, rgb, _, seg = pybullet.getCameraImage(
            SIZE, SIZE, view, projection, renderer=pybullet.ER_TINY_RENDERER, physicsClientId=client
        )
        obs = np.concatenate([rng.normal(size=6), [width], q, [1.0 if width > 0.04 else -1.0]])
        act = np.concatenate([rng.normal(size=6), [rng.choice([-1.0, 1.0])]])
        np.savez(
            split / f"episode_{FIRST + k:07d}.npz",
            rgb_static=np.asarray(rgb, np.uint8).reshape(SIZE, SIZE, 4)[..., :3],
            robot_obs=obs,
            actions=act,
            rel_actions=np.clip(act, -1, 1),
            scene_obs=np.zeros(24),
        )
        robot_obs.append(obs)
        actions.append(act)
        masks.append((np.asarray(seg).reshape(SIZE, SIZE) & ((1 << 24) - 1)) == robot)
    pybullet.disconnect(client)
    language = {
        "ann": ["open the drawer", "push the blue block to the left"],
        "task": ["open_drawer", "push_left"],
        "emb": np.zeros((2, 1, 384)),
    }
    np.save(
        split / "lang_annotations" / "auto_lang_ann.npy",
        {"info": {"indx": WINDOWS, "episodes": []}, "language": language},
        allow_pickle=True,
    )
    return np.stack(robot_obs), np.stack(actions), np.stack(masks)
