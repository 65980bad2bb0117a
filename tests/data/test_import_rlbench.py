"""RLBench importer: a low_dim_obs.pkl pickled from classes named like RLBench's (registered only while the file is
written), PyRep-style cameras (negative focal lengths, camera-to-world extrinsics) and a robot base off the world
origin, checked against RLBench's own projection formula, pixel = K @ inverse(extrinsics) @ x."""

from __future__ import annotations

import json
import os
import pickle
import sys
import types

import numpy as np
import pytest
import torch
from PIL import Image

from vkt_chain import load_robot_spec
from vkt_data.importers import RLBenchConfig, SourceFormatError, import_rlbench
from vkt_data.store import EpisodeStore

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


def rlbench_pixels(points_world: np.ndarray, extrinsics: np.ndarray, intrinsics: np.ndarray) -> np.ndarray:
    """RLBench's convention, written out: x_cam = inverse(extrinsics) @ x, pixel = K @ x_cam / z."""
    cam = (np.linalg.inv(extrinsics) @ np.c_[points_world, np.ones(len(points_world))].T)[:3]
    uvw = intrinsics @ cam
    return (uvw[:2] / uvw[2]).T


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


@pytest.fixture(scope="module")
def rlbench_root(tmp_path_factory):
    root = tmp_path_factory.mktemp("rlbench")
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
    return root, truth


@pytest.fixture(scope="module")
def imported(rlbench_root, tmp_path_factory):
    out = tmp_path_factory.mktemp("rlbench_store")
    return out, import_rlbench(rlbench_root[0], out, n_points=50)


def test_fields_task_and_instruction_carry_over(rlbench_root, imported):
    root, truth = rlbench_root
    out, written = imported
    assert written == 2 and "rlbench" not in sys.modules
    episode = EpisodeStore(out).episode(1)
    q, observations = truth[1]
    assert (episode.task, episode.instruction, episode.env) == ("reach_target", "reach the red target", "rlbench")
    assert episode.metadata["source"] == "reach_target/variation0/episodes/episode1"
    assert (
        episode.metadata["variation"] == 0 and json.loads(episode.metadata["descriptions"])[1] == "touch the red ball"
    )
    np.testing.assert_array_equal(episode.joint_positions, q)
    expected_actions = np.stack([np.r_[o["gripper_pose"], o["gripper_open"]] for o in observations])
    np.testing.assert_array_equal(episode.actions, expected_actions.astype(np.float32))
    assert episode.camera_names == CAMERAS
    with Image.open(root / "reach_target/variation0/episodes/episode1/left_shoulder_rgb/3.png") as png:
        np.testing.assert_array_equal(episode.images["left_shoulder"][3], np.asarray(png))


def test_chain_follows_rlbench_projection_with_the_estimated_base(rlbench_root, imported, tmp_path):
    _, truth = rlbench_root
    store = EpisodeStore(imported[0])
    chain = load_robot_spec("panda").chain()
    for n in range(2):
        episode = store.episode(n)
        np.testing.assert_allclose(json.loads(episode.metadata["world_from_base"]), WORLD_FROM_BASE, atol=1e-9)
        q, observations = truth[n]
        points = chain.points_3d(torch.as_tensor(q), n_points=50).numpy()  # (S, N, 3) in the base frame
        points_world = points @ WORLD_FROM_BASE[:3, :3].T + WORLD_FROM_BASE[:3, 3]
        for s in range(STEPS):
            for c, camera in enumerate(CAMERAS):
                misc = observations[s]["misc"]
                expected = rlbench_pixels(
                    points_world[s], misc[f"{camera}_camera_extrinsics"], misc[f"{camera}_camera_intrinsics"]
                )
                np.testing.assert_allclose(episode.chains[s, c], expected, atol=1e-3)
        assert episode.chain_visible.mean() > 0.5
    # a given base pose is used as is, and gives the same chains
    config = {"base_pose": WORLD_FROM_BASE.tolist(), "cameras": list(CAMERAS)}  # as a params file gives it
    assert import_rlbench(rlbench_root[0], tmp_path, n_points=50, config=config) == 2
    np.testing.assert_allclose(EpisodeStore(tmp_path).array(0, "chains"), store.array(0, "chains"), atol=1e-3)


def test_a_second_import_resumes_and_writes_nothing(rlbench_root, imported):
    out, _ = imported
    before = {p.name: p.stat().st_mtime_ns for p in out.iterdir()}
    assert import_rlbench(rlbench_root[0], out, n_points=50) == 0
    assert {p.name: p.stat().st_mtime_ns for p in out.iterdir()} == before


def test_missing_keys_and_foreign_classes_are_named(rlbench_root, tmp_path):
    _, truth = rlbench_root
    folder = tmp_path / "reach_target" / "variation0" / "episodes" / "episode0"
    for c in CAMERAS:
        (folder / f"{c}_rgb").mkdir(parents=True)
        Image.fromarray(np.zeros((SIZE, SIZE, 3), np.uint8)).save(folder / f"{c}_rgb/0.png")
    observation = dict(truth[0][1][0], misc=dict(truth[0][1][0]["misc"]))
    del observation["misc"]["left_shoulder_camera_intrinsics"]
    write_demo(folder / "low_dim_obs.pkl", [observation])
    with pytest.raises(SourceFormatError, match=r"low_dim_obs\.pkl: missing key 'left_shoulder_camera_intrinsics'"):
        import_rlbench(tmp_path, tmp_path / "out", config=RLBenchConfig(base_pose=np.eye(4)))
    del observation["gripper_pose"]
    write_demo(folder / "low_dim_obs.pkl", [observation])
    with pytest.raises(SourceFormatError, match=r"observation 0 has no 'gripper_pose'"):
        import_rlbench(tmp_path, tmp_path / "out")

    class Payload:  # a pickle that would run a command when loaded
        def __reduce__(self):
            return (os.system, ("echo unsafe",))

    (folder / "low_dim_obs.pkl").write_bytes(pickle.dumps(Payload()))
    with pytest.raises(SourceFormatError, match="should not hold"):
        import_rlbench(tmp_path, tmp_path / "out")
