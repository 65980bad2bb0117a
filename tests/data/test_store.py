"""The episode store: round trips, atomic appends that survive a kill, and errors naming file and field."""

from __future__ import annotations

import h5py
import numpy as np
import pytest

from vkt_data.store import CorruptDataset, EpisodeStore, finished_episodes, write_episode


def test_round_trip_keeps_every_field(tmp_path, episodes):
    for i, episode in enumerate(episodes):
        write_episode(tmp_path, i, episode)
    store = EpisodeStore(tmp_path)
    assert len(store) == len(episodes)
    back = store.episode(1)
    original = episodes[1]
    assert (back.env, back.robot, back.task, back.instruction) == (
        original.env,
        original.robot,
        original.task,
        original.instruction,
    )
    assert back.camera_names == original.camera_names and back.segments == original.segments
    assert back.metadata == {"seed": 1}
    for name in ("joint_positions", "actions", "intrinsics", "world_to_camera", "chains", "chain_visible"):
        np.testing.assert_array_equal(getattr(back, name), getattr(original, name))
    for camera in original.camera_names:
        np.testing.assert_array_equal(back.images[camera], original.images[camera])
    np.testing.assert_array_equal(store.images(1, "cam2", 5), original.images["cam2"][5])  # one frame, one chunk
    assert store.file(1)["images/cam0"].chunks == (1, 48, 48, 3)


def test_a_killed_write_leaves_only_whole_episodes_and_resume_appends(tmp_path, episodes, monkeypatch):
    write_episode(tmp_path, 0, episodes[0])

    def killed(*args, **kwargs):
        raise KeyboardInterrupt  # the process dies in the middle of writing episode 1

    monkeypatch.setattr(h5py.Group, "create_dataset", killed)
    with pytest.raises(KeyboardInterrupt):
        write_episode(tmp_path, 1, episodes[1])
    monkeypatch.undo()
    assert sorted(p.name for p in tmp_path.iterdir()) == ["episode_000000.h5"]  # no partial file
    assert finished_episodes(tmp_path) == 1
    write_episode(tmp_path, 1, episodes[1])
    assert finished_episodes(tmp_path) == 2 and len(EpisodeStore(tmp_path)) == 2


def test_corrupt_file_and_missing_field_name_the_file_and_field(tmp_path, episodes):
    path = write_episode(tmp_path, 0, episodes[0])
    with h5py.File(path, "a") as f:
        del f["chains"]
    with pytest.raises(CorruptDataset, match=r"episode_000000\.h5: missing field 'chains'"):
        EpisodeStore(tmp_path)
    path.write_bytes(b"not an hdf5 file")
    with pytest.raises(CorruptDataset, match=r"corrupt episode file .*episode_000000\.h5"):
        EpisodeStore(tmp_path)
    with pytest.raises(FileNotFoundError, match="dataset folder not found"):
        EpisodeStore(tmp_path / "missing")


def test_schema_version_is_checked(tmp_path, episodes):
    path = write_episode(tmp_path, 0, episodes[0])
    with h5py.File(path, "a") as f:
        f.attrs["schema_version"] = 99
    with pytest.raises(CorruptDataset, match="schema version 99, this code reads 1"):
        EpisodeStore(tmp_path)


def test_episode_rejects_inconsistent_shapes(episodes):
    from dataclasses import replace

    with pytest.raises(ValueError, match=r"episode field chains has shape \(12, 2, 20, 2\)"):
        replace(episodes[0], chains=episodes[0].chains[:, :2])
