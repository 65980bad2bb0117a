"""Keypoint importer: annotation.json folders in our documented format; the chain runs through the annotated
keypoints along the edges, and skips links touching an unannotated one. Also the importer registry."""

from __future__ import annotations

import json

import numpy as np
import pytest
import torch

from helpers.keypoint_files import EDGES, HEIGHT, NAMES, WIDTH, write_video, write_videos
from vkt_chain import KeypointChain
from vkt_data.importers import IMPORTERS, SourceFormatError, import_dataset, import_keypoints
from vkt_data.store import EpisodeStore


@pytest.fixture(scope="module")
def videos(tmp_path_factory):
    root = tmp_path_factory.mktemp("openx")
    actions = np.arange(6, dtype=np.float32).reshape(3, 2)
    return root, write_videos(root, actions), actions


def distance_to_segments(points: np.ndarray, segments: list[tuple[np.ndarray, np.ndarray]]) -> np.ndarray:
    distances = []
    for a, b in segments:
        t = np.clip(((points - a) @ (b - a)) / ((b - a) @ (b - a)), 0, 1)
        distances.append(np.linalg.norm(points - (a + t[:, None] * (b - a)), axis=-1))
    return np.min(distances, axis=0)


def test_chain_passes_through_the_annotated_keypoints(videos, tmp_path):
    root, keypoints, actions = videos
    assert import_keypoints(root, tmp_path, n_points=41) == 2
    store = EpisodeStore(tmp_path)
    episode, short = store.episode(0), store.episode(1)
    assert (episode.env, episode.robot, episode.camera_names) == ("openx/bridge", "", ("image",))
    assert episode.instruction == episode.task == "put the spoon in the pot"
    assert episode.metadata["source"] == "bridge_0001" and json.loads(episode.metadata["keypoint_names"]) == NAMES
    assert episode.joint_positions.shape == (3, 0) and short.actions.shape == (2, 0)
    np.testing.assert_array_equal(episode.actions, actions)
    np.testing.assert_array_equal(episode.world_to_camera, np.broadcast_to(np.eye(4), (3, 1, 4, 4)))
    assert episode.images["image"].shape == (3, HEIGHT, WIDTH, 3) and episode.images["image"][2, 0, 0, 0] == 20

    marks = torch.as_tensor(keypoints)
    expected = KeypointChain(tuple(map(tuple, EDGES)), 4).render(
        marks[..., :2], WIDTH, HEIGHT, keypoint_visible=marks[..., 2] > 0.5, n_points=41
    )
    np.testing.assert_allclose(episode.chains[:, 0], expected.pixels.numpy(), atol=1e-5)
    np.testing.assert_array_equal(episode.chain_visible[:, 0], expected.visible.numpy())
    for s in range(3):
        kp = keypoints[s, :, :2]
        edges = [(kp[a], kp[b]) for a, b in EDGES if keypoints[s, a, 2] and keypoints[s, b, 2]]
        points = episode.chains[s, 0][episode.chain_visible[s, 0]]
        assert len(points) == 41
        assert distance_to_segments(points, edges).max() < 1e-4  # on the annotated links only
        np.testing.assert_allclose(points[0], kp[0], atol=1e-4)  # the chain starts at the first keypoint
        np.testing.assert_allclose(points[-1], kp[3] if s != 1 else kp[2], atol=1e-4)  # ... ends at the last link's
    assert np.linalg.norm(episode.chains[1, 0] - keypoints[1, 3, :2], axis=-1).min() > 3  # unannotated: no points


def test_registry_resumes_and_names_unknown_formats(videos, tmp_path):
    root = videos[0]
    assert set(IMPORTERS) == {"calvin_dataset", "rlbench_dataset", "aloha_act", "lerobot", "keypoints"}
    assert import_dataset("keypoints", root, tmp_path, n_points=20) == 2
    before = {p.name: p.stat().st_mtime_ns for p in tmp_path.iterdir()}
    assert import_dataset("keypoints", root, tmp_path, n_points=20) == 0
    assert {p.name: p.stat().st_mtime_ns for p in tmp_path.iterdir()} == before
    with pytest.raises(ValueError, match="did you mean 'keypoints'"):
        import_dataset("keypoint", root, tmp_path)


def test_resuming_into_another_datasets_folder_is_refused(videos, tmp_path):
    import_dataset("keypoints", videos[0], tmp_path, n_points=20)
    other = tmp_path.parent / f"{tmp_path.name}_other"
    write_video(other / "aloha_0007", videos[1], None, dataset="aloha")
    write_video(other / "aloha_0008", videos[1], None, dataset="aloha")
    write_video(other / "aloha_0009", videos[1], None, dataset="aloha")
    with pytest.raises(ValueError, match="holds another dataset"):
        import_keypoints(other, tmp_path)


def test_missing_keys_and_bad_shapes_are_named(videos, tmp_path):
    folder = tmp_path / "clip"
    write_video(folder, videos[1][:1], None)
    annotation = json.loads((folder / "annotation.json").read_text())
    (folder / "annotation.json").write_text(json.dumps({k: v for k, v in annotation.items() if k != "edges"}))
    with pytest.raises(SourceFormatError, match=r"clip/annotation\.json: missing key 'edges'"):
        import_keypoints(tmp_path, tmp_path / "out")
    annotation["frames"][0]["keypoints"] = annotation["frames"][0]["keypoints"][:3]
    (folder / "annotation.json").write_text(json.dumps(annotation))
    with pytest.raises(SourceFormatError, match=r"frames\[0\]\.keypoints has shape \(3, 3\); expected \(4, 3\)"):
        import_keypoints(tmp_path, tmp_path / "out")


@pytest.mark.parametrize("mark", [[float("nan"), 20.0, 1], [30.0, float("inf"), 0], [30.0, 20.0, float("nan")]])
def test_a_keypoint_that_is_not_finite_is_refused_naming_its_frame_and_index(videos, tmp_path, mark):
    """JSON reads NaN and Infinity: a NaN keypoint marked visible made a collapsed chain that counted as seen."""
    keypoints = videos[1].copy()
    keypoints[2, 1] = mark
    write_video(tmp_path / "clip", keypoints, None)
    with pytest.raises(SourceFormatError, match=r"clip/annotation\.json: frames\[2\]\.keypoints\[1\] is \["):
        import_keypoints(tmp_path, tmp_path / "out")
    assert not list((tmp_path / "out").glob("episode_*.h5"))


def test_written_annotation_reads_back_through_the_importer(tmp_path):
    from vkt_data.importers import write_annotation

    rng = np.random.default_rng(0)
    images = rng.integers(0, 255, size=(4, HEIGHT, WIDTH, 3), dtype=np.uint8)
    keypoints = rng.uniform(5, 40, size=(4, len(NAMES), 2))
    visible = np.ones((4, len(NAMES)), dtype=bool)
    visible[2, 0] = False
    actions = rng.normal(size=(4, 3)).astype(np.float32)
    folder = write_annotation(
        tmp_path / "videos" / "v0",
        dataset="toy",
        instruction="wave",
        keypoint_names=NAMES,
        edges=EDGES,
        images=images,
        keypoints=keypoints,
        visible=visible,
        actions=actions,
        camera="front",
    )
    assert sorted(p.name for p in folder.parent.iterdir()) == ["v0"]  # no temporary folder left behind
    assert import_keypoints(tmp_path / "videos", tmp_path / "store", n_points=30) == 1
    episode = EpisodeStore(tmp_path / "store").episode(0)
    assert episode.env == "openx/toy" and episode.camera_names == ("front",)
    np.testing.assert_array_equal(episode.images["front"], images)  # PNG is lossless
    np.testing.assert_allclose(episode.actions, actions, rtol=1e-6)
    expected = KeypointChain(tuple(map(tuple, EDGES)), len(NAMES)).render(
        torch.from_numpy(keypoints.round(3)), WIDTH, HEIGHT, keypoint_visible=torch.from_numpy(visible), n_points=30
    )
    np.testing.assert_allclose(episode.chains[:, 0], expected.pixels.numpy(), atol=1e-4)
    np.testing.assert_array_equal(episode.chain_visible[:, 0], expected.visible.numpy())


def _not_finite() -> np.ndarray:
    keypoints = np.full((2, len(NAMES), 2), 10.0)
    keypoints[1, 2, 0] = np.nan
    return keypoints


@pytest.mark.parametrize(
    "keypoints, visible, message",
    [
        (np.zeros((2, 3, 2)), np.ones((2, 3), bool), r"keypoints must be \(2, 4, 2\)"),
        # the importer refuses such a file (above), so the writer refuses to make one, naming the keypoint
        (_not_finite(), np.ones((2, len(NAMES)), bool), r"annotation\.json: frames\[1\]\.keypoints\[2\]\[0\] is nan"),
    ],
    ids=["mismatched", "not finite"],
)
def test_write_annotation_refuses_bad_keypoints_and_writes_nothing(tmp_path, keypoints, visible, message):
    from vkt_data.importers import write_annotation

    with pytest.raises(ValueError, match=message):
        write_annotation(
            tmp_path / "v",
            dataset="toy",
            instruction="wave",
            keypoint_names=NAMES,
            edges=EDGES,
            images=np.zeros((2, HEIGHT, WIDTH, 3), np.uint8),
            keypoints=keypoints,
            visible=visible,
        )
    assert list(tmp_path.iterdir()) == []  # neither the folder nor its temporary one
