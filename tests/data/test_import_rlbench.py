"""RLBench importer: a low_dim_obs.pkl pickled from classes named like RLBench's (registered only while the file is
written), PyRep-style cameras (negative focal lengths, camera-to-world extrinsics) and a robot base off the world
origin, checked against RLBench's own projection formula, pixel = K @ inverse(extrinsics) @ x."""

from __future__ import annotations

import json
import os
import pickle
import re
import shutil
import sys

import numpy as np
import pytest
import torch
from PIL import Image

from helpers.rlbench_files import CAMERAS, SIZE, STEPS, WORLD_FROM_BASE, write_demo, write_rlbench_dataset
from vkt_chain import load_robot_spec
from vkt_data.importers import RLBenchDatasetConfig, SourceFormatError, import_rlbench_dataset
from vkt_data.store import EpisodeStore


def rlbench_pixels(points_world: np.ndarray, extrinsics: np.ndarray, intrinsics: np.ndarray) -> np.ndarray:
    """RLBench's convention, written out: x_cam = inverse(extrinsics) @ x, pixel = K @ x_cam / z."""
    cam = (np.linalg.inv(extrinsics) @ np.c_[points_world, np.ones(len(points_world))].T)[:3]
    uvw = intrinsics @ cam
    return (uvw[:2] / uvw[2]).T


@pytest.fixture(scope="module")
def rlbench_root(tmp_path_factory):
    root = tmp_path_factory.mktemp("rlbench")
    return root, write_rlbench_dataset(root)


@pytest.fixture(scope="module")
def imported(rlbench_root, tmp_path_factory):
    out = tmp_path_factory.mktemp("rlbench_store")
    return out, import_rlbench_dataset(rlbench_root[0], out, n_points=50)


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
    assert import_rlbench_dataset(rlbench_root[0], tmp_path, n_points=50, config=config) == 2
    np.testing.assert_allclose(EpisodeStore(tmp_path).array(0, "chains"), store.array(0, "chains"), atol=1e-3)


def test_a_second_import_resumes_and_writes_nothing(rlbench_root, imported):
    out, _ = imported
    before = {p.name: p.stat().st_mtime_ns for p in out.iterdir()}
    assert import_rlbench_dataset(rlbench_root[0], out, n_points=50) == 0
    assert {p.name: p.stat().st_mtime_ns for p in out.iterdir()} == before


def test_an_episode_folder_without_its_observations_is_named_not_skipped(rlbench_root, tmp_path):
    """An episode whose low_dim_obs.pkl is missing was left out, and the others reported as the dataset."""
    source = tmp_path / "rlbench"
    shutil.copytree(rlbench_root[0], source)
    episode = source / "reach_target" / "variation0" / "episodes" / "episode1"
    (episode / "low_dim_obs.pkl").unlink()
    missing = rf"{re.escape(str(episode))}: an episode folder without low_dim_obs\.pkl, its observations \(1 of 2"
    with pytest.raises(SourceFormatError, match=missing):
        import_rlbench_dataset(source, tmp_path / "out", n_points=50)
    assert not list((tmp_path / "out").glob("episode_*.h5"))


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
        import_rlbench_dataset(tmp_path, tmp_path / "out", config=RLBenchDatasetConfig(base_pose=np.eye(4)))
    del observation["gripper_pose"]
    write_demo(folder / "low_dim_obs.pkl", [observation])
    with pytest.raises(SourceFormatError, match=r"observation 0 has no 'gripper_pose'"):
        import_rlbench_dataset(tmp_path, tmp_path / "out")

    class Payload:  # a pickle that would run a command when loaded
        def __reduce__(self):
            return (os.system, ("echo unsafe",))

    (folder / "low_dim_obs.pkl").write_bytes(pickle.dumps(Payload()))
    with pytest.raises(SourceFormatError, match="should not hold"):
        import_rlbench_dataset(tmp_path, tmp_path / "out")
