"""ALOHA ACT importer: HDF5 episodes whose top-camera images MuJoCo renders from gym_aloha's MJCF at the episode's
joints (set the way gym_aloha's sim sets them), so the imported chain is checked against a segmentation render."""

from __future__ import annotations

import os

os.environ.setdefault("MUJOCO_GL", "osmesa")
os.environ.setdefault("PYOPENGL_PLATFORM", os.environ["MUJOCO_GL"])

import h5py
import numpy as np
import pytest
import torch

from helpers.aloha_act_files import HEIGHT, STEPS, WIDTH, physics_qpos, write_act_episodes, write_real_robot_episode
from vkt_chain import Camera, ChainAgreement, chain_agreement, load_robot_spec, render_chain
from vkt_data.importers import SourceFormatError, import_aloha_act
from vkt_data.store import EpisodeStore

mujoco = pytest.importorskip("mujoco")
pytestmark = pytest.mark.sim


@pytest.fixture(scope="module")
def act_folder(tmp_path_factory):
    """Two episodes in sim_transfer_cube_scripted/; returns (folder, qpos, actions, robot masks)."""
    folder = tmp_path_factory.mktemp("act") / "sim_transfer_cube_scripted"
    folder.mkdir()
    return folder, *write_act_episodes(folder)


@pytest.fixture(scope="module")
def imported(act_folder, tmp_path_factory):
    out = tmp_path_factory.mktemp("aloha_store")
    return out, import_aloha_act(act_folder[0], out, n_points=80)


def test_joints_actions_and_images_carry_over(act_folder, imported):
    folder, qpos, actions, _ = act_folder
    out, written = imported
    assert written == 2
    store = EpisodeStore(out)
    episode = store.episode(1)
    assert (episode.env, episode.robot, episode.task) == ("aloha", "aloha", "sim_transfer_cube_scripted")
    assert episode.instruction == "sim transfer cube scripted" and episode.metadata["source"] == "episode_1.hdf5"
    expected = np.stack([physics_qpos(q) for q in qpos[1]])  # gym_aloha's own gripper constants
    names = load_robot_spec("aloha").load_model().joint_names
    assert names[6:8] == ("vx300s_left/left_finger", "vx300s_left/right_finger")
    np.testing.assert_allclose(episode.joint_positions, expected, rtol=0, atol=1e-12)
    np.testing.assert_array_equal(episode.actions, actions[1].astype(np.float32))
    with h5py.File(folder / "episode_1.hdf5") as f:
        np.testing.assert_array_equal(episode.images["top"], f["observations/images/top"][()])


def test_chain_matches_render_chain_and_lands_on_the_rendered_arms(act_folder, imported):
    _, _, _, masks = act_folder
    store = EpisodeStore(imported[0])
    spec = load_robot_spec("aloha")
    model = mujoco.MjModel.from_xml_path(str(spec.model_path))
    data = mujoco.MjData(model)
    mujoco.mj_forward(model, data)
    camera = Camera.from_mujoco(model, data, "top", WIDTH, HEIGHT)  # a fixed camera
    counts = ChainAgreement(0, 0, 0, 0)
    for index in range(2):
        episode = store.episode(index)
        expected = render_chain(spec.chain(), torch.as_tensor(episode.joint_positions), [camera], n_points=80)
        np.testing.assert_allclose(episode.chains, expected.pixels.numpy(), atol=1e-3)
        np.testing.assert_array_equal(episode.chain_visible, expected.visible.numpy())
        np.testing.assert_allclose(episode.world_to_camera[0, 0], camera.world_to_camera, atol=1e-9)
        for s in range(STEPS):
            chain, visible = episode.chains[s, 0], episode.chain_visible[s, 0]
            counts += chain_agreement(chain, masks[index][s], visible=visible, tolerance_px=0)
    assert counts.seen >= 200, "the forearms and grippers should be in the top camera's view (the bases are not)"
    assert counts.fraction >= 0.9, f"only {counts.fraction:.0%} of chain points on the rendered arms"


def test_a_second_import_resumes_and_writes_nothing(act_folder, imported):
    out, _ = imported
    before = {p.name: p.stat().st_mtime_ns for p in out.iterdir()}
    assert import_aloha_act(act_folder[0], out, n_points=80) == 0
    assert {p.name: p.stat().st_mtime_ns for p in out.iterdir()} == before


def test_a_missing_key_or_camera_names_the_file(tmp_path):
    folder = tmp_path / "act"
    folder.mkdir()
    with h5py.File(folder / "episode_0.hdf5", "w") as f:
        f.create_dataset("observations/qpos", data=np.zeros((2, 14)))
        f.create_dataset("observations/images/top", data=np.zeros((2, 48, 64, 3), np.uint8))
    with pytest.raises(SourceFormatError, match=r"episode_0\.hdf5: missing key 'action'"):
        import_aloha_act(folder, tmp_path / "out")
    with h5py.File(folder / "episode_0.hdf5", "a") as f:
        f.create_dataset("action", data=np.zeros((2, 12)))
    with pytest.raises(SourceFormatError, match=r"action has shape \(2, 12\); expected \(2, 14\)"):
        import_aloha_act(folder, tmp_path / "out")
    with h5py.File(folder / "episode_0.hdf5", "a") as f:
        del f["action"]
        f.create_dataset("action", data=np.zeros((2, 14)))
    with pytest.raises(
        SourceFormatError, match=r"episode_0\.hdf5: no camera \['angle'\] in observations/images; it has \['top'\]$"
    ):
        import_aloha_act(folder, tmp_path / "out", cameras=("angle",))


def test_a_real_robot_recording_names_its_cameras_and_what_it_needs(tmp_path):
    folder = tmp_path / "aloha_real"
    folder.mkdir()
    write_real_robot_episode(folder / "episode_0.hdf5")
    with pytest.raises(SourceFormatError) as error:
        import_aloha_act(folder, tmp_path / "out")
    message = str(error.value)
    assert message.startswith(
        f"{folder / 'episode_0.hdf5'}: a real-robot recording (sim: False) with cameras "
        "['cam_high', 'cam_left_wrist', 'cam_low', 'cam_right_wrist']"
    )
    assert (
        "lerobot format's cameras option, each camera's intrinsics and world_to_camera from your calibration" in message
    )


def test_an_episode_file_that_is_not_hdf5_is_named(tmp_path):
    folder = tmp_path / "act"
    folder.mkdir()
    (folder / "episode_1.hdf5").write_text("qpos,action\n0,0\n")  # a CSV under ACT's name
    with pytest.raises(SourceFormatError, match=r"episode_1\.hdf5: not a readable ACT episode \(HDF5\): Unable to"):
        import_aloha_act(folder, tmp_path / "out")
    assert not (tmp_path / "out").exists() or not any((tmp_path / "out").glob("episode_*"))
