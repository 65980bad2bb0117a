"""A tiny RLBench dataset as RLBench saves one: per episode a low_dim_obs.pkl pickled from classes named like
RLBench's (registered only while the file is written) and one PNG folder per camera, with PyRep-style cameras
(negative focal lengths, camera-to-world extrinsics) and a robot base off the world origin. The RLBench importer's
tests (test_import_rlbench.py) and the pipeline's import-and-train test (tests/pipeline) read it."""

from __future__ import annotations

import pickle
import sys
import types
from pathlib import Path

import numpy as np
import torch
from PIL import Image

from vkt_chain import load_robot_spec

SIZE, STEPS = 64, 5
CAMERAS = ("front", "left_shoulder", "right_shoulder")
TIPS = ["panda_leftfinger_tip", "panda_rightfinger_tip"]
yaw = 0.3
WORLD_FROM_BASE = np.array(
    [[np.cos(yaw), -np.sin(yaw), 0, -0.3], [np.sin(yaw), np.cos(yaw), 0, 0.05], [0, 0, 1, 0.75], [0, 0, 0, 1]]
)


def pyrep_camera(eye, target=(0.0, 0.0, 1.1)) -> tuple[np.ndarray, np.ndarray]:
    """(camera-to-world extrinsics, intrinsics) as PyRep reports them: the sensor looks along +z with x to the
    image's left and y up, and the focal lengths are negative."""
    eye = np.asarray(eye, dtype=np.float64)
    forward = (np.asarray(target) - eye) / np.linalg.norm(np.asarray(target) - eye)
    right = np.cross(forward, [0.0, 0.0, 1.0])
    right /= np.linalg.norm(right)
    down = np.cross(forward, right)
    extrinsics = np.eye(4)
    extrinsics[:3, :3] = np.stack([-right, -down, forward], axis=1)  # sensor axes in world coordinates
    extrinsics[:3, 3] = eye
    f = SIZE / (2 * np.tan(np.radians(40) / 2))
    return extrinsics, np.array([[-f, 0, SIZE / 2], [0, -f, SIZE / 2], [0, 0, 1]])


def write_demo(path, observations: list[dict]) -> None:
    """Pickle a Demo of Observations under RLBench's module and class names, then forget the fake modules."""
    observation_module, demo_module = types.ModuleType("rlbench.backend.observation"), types.ModuleType("rlbench.demo")
    Observation = type("Observation", (), {"__module__": observation_module.__name__})
    Demo = type("Demo", (), {"__module__": demo_module.__name__})
    observation_module.Observation, demo_module.Demo = Observation, Demo
    modules = {
        "rlbench": types.ModuleType("rlbench"),
        "rlbench.backend": types.ModuleType("rlbench.backend"),
        "rlbench.backend.observation": observation_module,
        "rlbench.demo": demo_module,
    }
    demo = Demo()
    demo._observations, demo.random_seed = [], np.random.RandomState(0).get_state()
    for attributes in observations:
        demo._observations.append(Observation())
        demo._observations[-1].__dict__.update(attributes)
    sys.modules.update(modules)
    try:
        path.write_bytes(pickle.dumps(demo))
    finally:
        for name in modules:
            del sys.modules[name]


def write_rlbench_dataset(root: Path) -> dict[int, tuple[np.ndarray, list[dict]]]:
    """Two episodes of reach_target/variation0 in the folder `root`; returns per episode (joints, observations)."""
    variation = root / "reach_target" / "variation0"
    (variation / "episodes").mkdir(parents=True)
    (variation / "variation_descriptions.pkl").write_bytes(pickle.dumps(["reach the red target", "touch the red ball"]))
    robot, rng = load_robot_spec("panda").load_model(), np.random.default_rng(2)
    home = load_robot_spec("panda").home_posture()
    truth = {}
    for n in range(2):
        folder = variation / "episodes" / f"episode{n}"
        q = home + rng.uniform(-0.4, 0.4, size=(STEPS, 9)) * np.r_[np.ones(7), 0, 0]
        q[:, 7:] = rng.uniform(0, 0.04, size=(STEPS, 1))
        tip = robot.frame_positions(torch.as_tensor(q), TIPS).mean(-2).numpy()
        tip_world = tip @ WORLD_FROM_BASE[:3, :3].T + WORLD_FROM_BASE[:3, 3]
        quaternion = rng.normal(size=(STEPS, 4))
        pose = np.c_[tip_world, quaternion / np.linalg.norm(quaternion, axis=1, keepdims=True)]
        observations = []
        for s in range(STEPS):
            misc = {"front_camera_near": 0.01, "front_camera_far": 4.5}
            for c, eye in zip(CAMERAS, ([1.4, 0.0, 1.6], [0.3, 0.9, 1.7], [0.3, -0.9, 1.7]), strict=True):
                E, K = pyrep_camera(np.asarray(eye) + np.array([0.01 * s, 0, 0]))  # cameras may move between steps
                misc[f"{c}_camera_extrinsics"], misc[f"{c}_camera_intrinsics"] = E, K
            observations.append(
                {
                    "front_rgb": None,
                    "joint_velocities": np.zeros(7),
                    "joint_positions": q[s, :7],
                    "gripper_open": float(s < 3),
                    "gripper_pose": pose[s],
                    "gripper_joint_positions": q[s, 7:],
                    "misc": misc,
                }
            )
            for c in CAMERAS:
                (folder / f"{c}_rgb").mkdir(parents=True, exist_ok=True)
                Image.fromarray(rng.integers(0, 255, (SIZE, SIZE, 3), dtype=np.uint8)).save(folder / f"{c}_rgb/{s}.png")
        write_demo(folder / "low_dim_obs.pkl", observations)
        truth[n] = (q, observations)
    return truth
