"""Bad episodes refused where they enter: non-finite numbers at construction, damaged files named (file and field)
at open or at read, a damaged episode told apart from an intact one (what `prepare` keeps), and one layout per
folder (a resume with other image sizes or point counts is refused)."""

from __future__ import annotations

import subprocess
import sys
from dataclasses import replace
from pathlib import Path

import h5py
import numpy as np
import pytest

from vkt_data.store import CorruptDataset, EpisodeStore, finished_episodes, write_episode


def _with(episode, name: str, index: tuple, value: float):
    array = np.array(getattr(episode, name), copy=True)
    array[index] = value
    return replace(episode, **{name: array})


@pytest.mark.parametrize(
    ("name", "index", "value"),
    [
        ("actions", (3, 0), np.nan),
        ("joint_positions", (3, 2), np.inf),
        ("intrinsics", (3, 1, 0, 0), np.nan),
        ("world_to_camera", (3, 0, 2, 3), -np.inf),
    ],
)
def test_non_finite_values_are_refused_naming_the_field_and_step(episodes, name, index, value):
    with pytest.raises(ValueError, match=rf"episode of synthetic/reach: field {name} is not finite at step 3 "):
        _with(episodes[0], name, index, value)


def test_non_finite_chains_are_refused_at_visible_points_only(episodes):
    episode = episodes[0]
    step, camera, point = np.argwhere(episode.chain_visible)[40]
    with pytest.raises(ValueError, match=rf"field chains is not finite at step {step}, camera 'cam{camera}', point"):
        _with(episode, "chains", (step, camera, point), np.nan)
    hidden = episode.chain_visible.copy()
    hidden[step, camera, point] = False  # an invisible point may hold anything: the losses never read it
    chains = episode.chains.copy()
    chains[step, camera, point] = np.nan
    masked = replace(episode, chains=chains, chain_visible=hidden)
    assert np.isnan(masked.chains[step, camera, point]).all()


def test_cameras_of_two_sizes_are_refused_naming_both(episodes, tmp_path):
    episode = episodes[0]
    first, other = episode.camera_names[:2]
    (_, h, w, _), half = episode.images[first].shape, episode.images[other][:, ::2, ::2]
    message = rf"synthetic/reach: camera '{other}' has {w // 2}x{h // 2}-pixel images, camera '{first}' {w}x{h}: "
    with pytest.raises(ValueError, match=message):  # was: written, then a numpy shape error at sampling
        write_episode(tmp_path, 0, replace(episode, images={**episode.images, other: half}))
    assert not list(tmp_path.iterdir())


WRITER = """
import resource, sys
sys.path.insert(0, sys.argv[1])
from conftest import synthetic_episode
from vkt_data.store import write_episode
episode = synthetic_episode()
resource.setrlimit(resource.RLIMIT_FSIZE, (8192, resource.getrlimit(resource.RLIMIT_FSIZE)[1]))
write_episode(sys.argv[2], 0, episode)
"""


def test_an_episode_that_does_not_fit_is_named_and_hdf5_closes_cleanly(tmp_path):
    tests = str(Path(__file__).parents[1])
    done = subprocess.run([sys.executable, "-c", WRITER, tests, str(tmp_path)], capture_output=True, text=True)
    assert done.returncode == 1 and "Exception ignored" not in done.stderr, done.stderr  # was: a crash, rc -11
    assert (
        done.stderr.strip()
        .splitlines()[-1]
        .startswith(
            f"vkt_core.atomic_files.NoSpaceError: cannot write {tmp_path}/episode_000000.h5: File too large (the file "
            "size limit, ulimit -f, is 8192 bytes); it needs "
        )
    ), done.stderr
    assert list(tmp_path.iterdir()) == []


def _damage(path, offset: int, length: int) -> None:
    with open(path, "r+b") as f:
        f.seek(offset)
        f.write(bytes(255 - b for b in range(length)))


def test_damaged_data_bytes_are_named_at_read_and_the_episode_is_not_intact(tmp_path, episodes):
    for i in range(2):
        write_episode(tmp_path, i, episodes[i])
    path = tmp_path / "episode_000001.h5"
    with h5py.File(path, "r") as f:
        chunk = f["actions"].id.get_chunk_info(0)
    assert EpisodeStore.is_intact(path) and finished_episodes(tmp_path, verify=True) == 2
    _damage(path, chunk.byte_offset + 8, 16)  # inside the action values: without a checksum, wrong numbers
    store = EpisodeStore(tmp_path)  # the layout is whole: the store opens
    with pytest.raises(CorruptDataset, match=r"corrupt episode file .*episode_000001\.h5: cannot read field 'actions'"):
        store.array(1, "actions")
    with pytest.raises(CorruptDataset, match=r"episode_000001\.h5: cannot read field 'actions'"):
        store.episode(1)
    assert not EpisodeStore.is_intact(path) and EpisodeStore.is_intact(tmp_path / "episode_000000.h5")
    assert finished_episodes(tmp_path) == 2  # present: what a resume used to count as done
    assert finished_episodes(tmp_path, verify=True) == 1  # intact: where `prepare` must record again
    write_episode(tmp_path, 1, episodes[1])  # recorded again over the damaged one
    assert finished_episodes(tmp_path, verify=True) == 2


def test_a_damaged_object_header_is_named_at_open(tmp_path, episodes):
    path = write_episode(tmp_path, 0, episodes[0])
    with h5py.File(path, "r") as f:
        header = h5py.h5o.get_info(f["chains"].id).addr
    _damage(path, header, 16)
    with pytest.raises(CorruptDataset, match=r"corrupt episode file .*episode_000000\.h5: cannot open field 'chains'"):
        EpisodeStore(tmp_path)  # was a bare KeyError('Unable to synchronously open object ...'), no file named
    assert not EpisodeStore.is_intact(path)


def test_inconsistent_shapes_in_a_file_are_named(tmp_path, episodes):
    path = write_episode(tmp_path, 0, episodes[0])
    with h5py.File(path, "a") as f:
        del f["chain_visible"]
        f.create_dataset("chain_visible", data=np.ones((12, 3, 19), dtype=bool))
    with pytest.raises(CorruptDataset, match=r"episode_000000\.h5: field 'chain_visible' has shape \(12, 3, 19\)"):
        EpisodeStore(tmp_path)


def test_a_resume_with_another_layout_is_refused_naming_the_field_and_both_values(tmp_path, episodes, make_episode):
    write_episode(tmp_path, 0, episodes[0])
    for episode, message in (
        (make_episode(size=32), r"image size \(W x H\) '32x32' differs from the '48x48' of the episodes already in"),
        (make_episode(n_points=10), r"chain points 10 differs from the 20"),
        (make_episode(cameras=2), r"cameras \('cam0', 'cam1'\) differs from the \('cam0', 'cam1', 'cam2'\)"),
        (replace(episodes[1], actions=episodes[1].actions[:, :5]), r"action size 5 differs from the 8"),
    ):
        with pytest.raises(ValueError, match=r"episode .*episode_000001\.h5: " + message):
            write_episode(tmp_path, 1, episode)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["episode_000000.h5"]  # nothing written
    write_episode(tmp_path, 1, episodes[1])  # the same layout: appended
    write_episode(tmp_path / "alone", 0, episodes[0])
    write_episode(tmp_path / "alone", 0, make_episode(size=32))  # no other episode: written over, any layout
    (tmp_path / "alone" / "episode_000000.h5").replace(tmp_path / "episode_000002.h5")  # mixed by hand
    with pytest.raises(ValueError, match=r"episode_000002\.h5: image size \(W x H\) '32x32' differs from the '48x48'"):
        EpisodeStore(tmp_path)  # a folder that mixes layouts is named at open
