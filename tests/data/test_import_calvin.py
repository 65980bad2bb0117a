"""Calvin importer: npz frames and auto_lang_ann.npy in Calvin's own layout, the images rendered by PyBullet with
Calvin's static camera and robot base, so the imported chain can be checked against a real segmentation mask."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from helpers.calvin_files import BASE, FIRST, SIZE, WINDOWS, calvin_camera, write_calvin_split
from vkt_chain import ChainAgreement, chain_agreement, load_robot_spec, project_points
from vkt_data.episode import Segment
from vkt_data.importers import (
    CalvinDatasetConfig,
    CalvinStaticCamera,
    SourceFormatError,
    import_calvin_dataset,
    import_dataset,
)
from vkt_data.importers.calvin_dataset import with_hydra_config
from vkt_data.store import EpisodeStore

pytestmark = pytest.mark.sim


@pytest.fixture(scope="module")
def calvin_split(tmp_path_factory):
    """A training split of 8 frames and 2 annotated windows; returns (folder, robot_obs, actions, masks)."""
    split = tmp_path_factory.mktemp("task_D_D") / "training"
    return split, *write_calvin_split(split)


@pytest.fixture(scope="module")
def imported(calvin_split, tmp_path_factory):
    out = tmp_path_factory.mktemp("calvin_store")
    config = CalvinDatasetConfig(camera=CalvinStaticCamera(tiny_renderer=True))  # our renders come from TinyRenderer
    as_params = {"camera": {"tiny_renderer": True}, "base_position": [-0.34, -0.46, 0.24]}  # a params-file dict
    written = import_dataset("calvin_dataset", calvin_split[0], out, n_points=60, config=as_params)
    return out, written, config


def test_windows_become_episodes_with_their_annotation_and_exact_fields(calvin_split, imported):
    split, robot_obs, actions, _ = calvin_split
    out, written, _ = imported
    assert written == 2
    store = EpisodeStore(out)
    first, second = store.episode(0), store.episode(1)
    assert (first.instruction, first.task, first.robot, first.env) == (
        "open the drawer",
        "open_drawer",
        "panda",
        "calvin",
    )
    assert first.segments == (Segment(0, 4, "open the drawer", "open_drawer"),)
    assert second.instruction == "push the blue block to the left" and second.length == 4
    assert second.metadata["source"] == "training/episode_0000104-0000107"
    # joints: the 7 arm angles of robot_obs, each finger half the opening width
    np.testing.assert_array_equal(second.joint_positions[:, :7], robot_obs[4:8, 7:14])
    np.testing.assert_array_equal(second.joint_positions[:, 7:], np.repeat(robot_obs[4:8, 6:7] / 2, 2, axis=1))
    np.testing.assert_array_equal(second.actions, actions[4:8].astype(np.float32))
    with np.load(split / f"episode_{FIRST + 5:07d}.npz") as frame:
        np.testing.assert_array_equal(second.images["static"][1], frame["rgb_static"])


def test_chain_matches_an_independent_projection_and_the_rendered_robot(calvin_split, imported):
    masks = calvin_split[3]
    store = EpisodeStore(imported[0])
    spec = load_robot_spec("panda")
    camera, _, _ = calvin_camera()
    counts = ChainAgreement(0, 0, 0, 0)
    for index, (start, end) in enumerate(WINDOWS):
        episode = store.episode(index)
        q = torch.as_tensor(episode.joint_positions)
        world_points = spec.chain().points_3d(q, n_points=60) + torch.as_tensor(BASE)  # base frame -> world
        expected = project_points(world_points, [camera])
        np.testing.assert_allclose(episode.chains, expected.pixels.numpy(), atol=1e-3)
        np.testing.assert_array_equal(episode.chain_visible, expected.visible.numpy())
        for s in range(end - start + 1):
            chain, visible = episode.chains[s, 0], episode.chain_visible[s, 0]
            counts += chain_agreement(chain, masks[start - FIRST + s], visible=visible, tolerance_px=1)
    assert counts.seen > 100, "the robot should be in view"
    assert counts.fraction >= 0.9, f"only {counts.fraction:.0%} of chain points on the rendered robot"
    # extrinsics are stored in the robot's base frame
    world_from_base = np.eye(4)
    world_from_base[:3, 3] = BASE
    np.testing.assert_allclose(
        store.episode(0).world_to_camera[2, 0], camera.world_to_camera @ world_from_base, atol=1e-6
    )


def test_a_second_import_resumes_and_writes_nothing(calvin_split, imported):
    out, _, config = imported
    before = {p.name: p.stat().st_mtime_ns for p in out.iterdir()}
    assert import_calvin_dataset(calvin_split[0], out, n_points=60, config=config) == 0
    assert {p.name: p.stat().st_mtime_ns for p in out.iterdir()} == before


def test_a_missing_key_names_the_file_and_the_key(tmp_path):
    split = tmp_path / "validation"
    (split / "lang_annotations").mkdir(parents=True)
    np.save(
        split / "lang_annotations" / "auto_lang_ann.npy",
        {"info": {"indx": [(0, 0)]}, "language": {"ann": ["lift the block"], "task": ["lift"]}},
        allow_pickle=True,
    )
    np.savez(split / "episode_0000000.npz", rgb_static=np.zeros((SIZE, SIZE, 3), np.uint8), actions=np.zeros(7))
    with pytest.raises(SourceFormatError, match=r"episode_0000000\.npz: missing key 'robot_obs'"):
        import_calvin_dataset(split, tmp_path / "out")
    np.savez(
        split / "episode_0000000.npz",
        rgb_static=np.zeros((SIZE, SIZE, 3), np.uint8),
        actions=np.zeros(7),
        robot_obs=np.zeros(14),
    )
    with pytest.raises(SourceFormatError, match=r"robot_obs has shape \(14,\); expected \(15\)"):
        import_calvin_dataset(split, tmp_path / "out")


def test_a_truncated_frame_names_its_file(tmp_path):
    split = tmp_path / "validation"
    (split / "lang_annotations").mkdir(parents=True)
    language = {"info": {"indx": [(0, 0)]}, "language": {"ann": ["lift the block"], "task": ["lift"]}}
    np.save(split / "lang_annotations" / "auto_lang_ann.npy", language, allow_pickle=True)
    frame = split / "episode_0000000.npz"
    np.savez(frame, rgb_static=np.zeros((SIZE, SIZE, 3), np.uint8), actions=np.zeros(7), robot_obs=np.zeros(15))
    frame.write_bytes(frame.read_bytes()[:1000])  # a download cut short
    with pytest.raises(SourceFormatError, match=rf"^{frame}: not a readable Calvin frame \(npz\): File is not a zip"):
        import_calvin_dataset(split, tmp_path / "out")


def test_the_recorded_hydra_config_overrides_camera_and_base(tmp_path):
    (tmp_path / ".hydra").mkdir()
    (tmp_path / ".hydra" / "merged_config.yaml").write_text(
        "cameras:\n  static:\n    fov: 12\n    width: 128\n    height: 128\n    look_from: [2.0, -2.0, 2.0]\n"
        "robot:\n  base_position: ${scene.robot_base_position}\n  base_orientation: [0, 0, 0.5]\n"
        "scene:\n  robot_base_position: [-0.3, -0.5, 0.2]\n"
    )
    config = with_hydra_config(tmp_path, CalvinDatasetConfig())
    assert (config.camera.fov, config.camera.width, config.camera.look_from) == (12, 128, (2.0, -2.0, 2.0))
    assert config.camera.look_at == CalvinStaticCamera().look_at
    assert config.base_position == (-0.3, -0.5, 0.2) and config.base_orientation == (0.0, 0.0, 0.5)
    c, s = np.cos(0.5), np.sin(0.5)
    np.testing.assert_allclose(config.world_from_base()[:3, :3], [[c, -s, 0], [s, c, 0], [0, 0, 1]], atol=1e-7)
    unchanged = CalvinDatasetConfig(use_hydra_config=False)
    assert with_hydra_config(tmp_path, unchanged) == unchanged
