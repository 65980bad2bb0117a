"""LeRobot importer: a tiny LeRobotDataset v3.0 (two episodes in one parquet file and one mp4, episodes listed out of
order, the second spanning two tasks), imported with a robot and cameras, and with keypoints."""

from __future__ import annotations

import json

import imageio_ffmpeg
import numpy as np
import pandas as pd
import pyarrow as pa
import pyarrow.parquet as pq
import pytest
import torch

from vkt_chain import Camera, KeypointChain, load_robot_spec, render_chain
from vkt_data.episode import Segment
from vkt_data.importers import LeRobotKeypoints, SourceFormatError, import_dataset, import_lerobot
from vkt_data.store import EpisodeStore

FPS, FRAMES, SIZE = 10, 10, 64
KEY = "observation.images.front"
EDGES = ((0, 1), (1, 2))


def frame_image(k: int) -> np.ndarray:
    """Frame k of the mp4: a flat colour unique to k and a bright square whose position moves with k."""
    image = np.empty((SIZE, SIZE, 3), np.uint8)
    image[:] = (20 + 11 * k, 230 - 9 * k, (60 + 37 * k) % 200)
    image[8 + 2 * k : 24 + 2 * k, 8:24] = 255
    return image


@pytest.fixture(scope="module")
def dataset(tmp_path_factory):
    root = tmp_path_factory.mktemp("lerobot") / "panda_reach"
    for folder in ("meta/episodes/chunk-000", "data/chunk-000", f"videos/{KEY}/chunk-000"):
        (root / folder).mkdir(parents=True)
    features = {
        "observation.state": {"dtype": "float32", "shape": [8]},
        "action": {"dtype": "float32", "shape": [8]},
        KEY: {"dtype": "video", "shape": [SIZE, SIZE, 3], "names": ["height", "width", "channels"]},
        "observation.keypoints": {"dtype": "float32", "shape": [9]},
    }
    for name in ("timestamp", "frame_index", "episode_index", "index", "task_index"):
        features[name] = {"dtype": "int64" if name != "timestamp" else "float32", "shape": [1]}
    (root / "meta/info.json").write_text(
        json.dumps(
            {
                "codebase_version": "v3.0",
                "fps": FPS,
                "features": features,
                "total_episodes": 2,
                "chunks_size": 1000,
                "data_path": "data/chunk-{chunk_index:03d}/file-{file_index:03d}.parquet",
                "video_path": "videos/{video_key}/chunk-{chunk_index:03d}/file-{file_index:03d}.mp4",
            }
        )
    )
    pd.DataFrame({"task_index": [0, 1]}, index=["reach the cup", "lift the cup"]).to_parquet(
        root / "meta/tasks.parquet"
    )
    rng = np.random.default_rng(3)
    home = load_robot_spec("panda").home_posture()
    state = (home[:8] + rng.uniform(-0.3, 0.3, (2 * FRAMES, 8))).astype(np.float32)
    state[:, 7] = rng.uniform(0, 0.04, 2 * FRAMES)
    keypoints = np.c_[rng.uniform(0, SIZE - 1, (2 * FRAMES, 6)), np.ones((2 * FRAMES, 3))][
        :, [0, 1, 6, 2, 3, 7, 4, 5, 8]
    ]
    keypoints[4, 8] = 0.0  # one unannotated keypoint
    frames = np.tile(np.arange(FRAMES), 2)
    table = pa.table(
        {
            "observation.state": list(state),
            "action": list(state + 0.01),
            "observation.keypoints": list(keypoints.astype(np.float32)),
            "timestamp": (frames / FPS).astype(np.float32),
            "frame_index": frames,
            "episode_index": np.repeat([0, 1], FRAMES),
            "index": np.arange(2 * FRAMES),
            "task_index": np.r_[np.zeros(FRAMES + 4), np.ones(FRAMES - 4)].astype(np.int64),
        }
    )
    pq.write_table(table, root / "data/chunk-000/file-000.parquet")
    episodes = pa.table(
        {
            "episode_index": [1, 0],
            "tasks": [["lift the cup", "reach the cup"], ["reach the cup"]],
            "length": [FRAMES] * 2,
            "data/chunk_index": [0, 0],
            "data/file_index": [0, 0],
            "dataset_from_index": [FRAMES, 0],
            "dataset_to_index": [2 * FRAMES, FRAMES],
            f"videos/{KEY}/chunk_index": [0, 0],
            f"videos/{KEY}/file_index": [0, 0],
            f"videos/{KEY}/from_timestamp": [FRAMES / FPS, 0.0],
            f"videos/{KEY}/to_timestamp": [2 * FRAMES / FPS, FRAMES / FPS],
            "stats/action/mean": [[0.0] * 8, [0.0] * 8],
        }
    )
    pq.write_table(episodes, root / "meta/episodes/chunk-000/file-000.parquet")
    writer = imageio_ffmpeg.write_frames(
        str(root / f"videos/{KEY}/chunk-000/file-000.mp4"),
        (SIZE, SIZE),
        fps=FPS,
        codec="libx264",
        quality=None,
        output_params=["-crf", "12"],
    )
    writer.send(None)
    for k in range(2 * FRAMES):
        writer.send(frame_image(k))
    writer.close()
    return root, state, keypoints


def front_camera() -> Camera:
    """A camera 1.6 m in front of the Panda, looking at its middle."""
    R = np.array([[0.0, 1.0, 0.0], [0.0, 0.0, -1.0], [-1.0, 0.0, 0.0]])  # looks along -x, image right = +y
    return Camera.from_opencv([[60.0, 0, 31.5], [0, 60.0, 31.5], [0, 0, 1]], R, -R @ [1.6, 0.0, 0.45], SIZE, SIZE)


def robot_options():
    return {
        "robot": "panda",
        "cameras": {KEY: front_camera()},
        "joint_map": {
            **{f"panda_joint{i + 1}": i for i in range(7)},
            "panda_finger_joint1": 7,
            "panda_finger_joint2": 7,
        },
    }


def test_robot_import_carries_state_actions_frames_and_tasks(dataset, tmp_path):
    root, state, _ = dataset
    assert import_lerobot(root, tmp_path, n_points=40, **robot_options()) == 2
    store = EpisodeStore(tmp_path)
    first, second = store.episode(0), store.episode(1)
    assert first.metadata["source"] == "episode_000000" and first.env == "lerobot/panda_reach"
    assert first.chain_visible.mean() > 0.8
    assert first.camera_names == ("front",) and first.instruction == "reach the cup" and first.segments == ()
    assert second.instruction == "reach the cup"  # its first frame's task, whatever the order of "tasks"
    assert second.segments == (
        Segment(0, 4, "reach the cup", "reach the cup"),
        Segment(4, 10, "lift the cup", "lift the cup"),
    )
    np.testing.assert_array_equal(second.joint_positions, state[FRAMES:][:, [0, 1, 2, 3, 4, 5, 6, 7, 7]])
    np.testing.assert_array_equal(second.actions, state[FRAMES:] + np.float32(0.01))
    written = np.stack([frame_image(k) for k in range(2 * FRAMES)]).astype(float)
    for index, episode in enumerate((first, second)):
        for t in range(FRAMES):  # frame t of episode e is mp4 frame round((from + t / fps) * fps)
            errors = np.abs(written - episode.images["front"][t]).mean(axis=(1, 2, 3))
            assert errors.argmin() == index * FRAMES + t and errors.min() < 6, f"episode {index} frame {t}"
    camera = robot_options()["cameras"][KEY]
    expected = render_chain(load_robot_spec("panda").chain(), torch.as_tensor(second.joint_positions), [camera], 40)
    np.testing.assert_allclose(second.chains, expected.pixels.numpy(), atol=1e-4)
    np.testing.assert_array_equal(second.chain_visible, expected.visible.numpy())
    np.testing.assert_allclose(second.world_to_camera[3, 0], camera.world_to_camera)
    before = {p.name: p.stat().st_mtime_ns for p in tmp_path.iterdir()}
    assert import_dataset("lerobot", root, tmp_path, n_points=40, **robot_options()) == 0  # resumes
    assert {p.name: p.stat().st_mtime_ns for p in tmp_path.iterdir()} == before


def test_keypoint_import_builds_chains_from_the_keypoint_column(dataset, tmp_path):
    root, _, keypoints = dataset
    options = LeRobotKeypoints(edges=EDGES, columns={KEY: "observation.keypoints"})
    assert import_lerobot(root, tmp_path, n_points=30, keypoints=options) == 2
    episode = EpisodeStore(tmp_path).episode(0)
    assert episode.robot == "" and episode.joint_positions.shape == (FRAMES, 0)
    np.testing.assert_array_equal(episode.intrinsics, np.broadcast_to(np.eye(3), (FRAMES, 1, 3, 3)))
    marks = torch.as_tensor(keypoints[:FRAMES].reshape(FRAMES, 3, 3), dtype=torch.float64)
    expected = KeypointChain(EDGES, 3).render(
        marks[..., :2], SIZE, SIZE, keypoint_visible=marks[..., 2] > 0.5, n_points=30
    )
    np.testing.assert_allclose(episode.chains[:, 0], expected.pixels.numpy(), atol=1e-4)
    np.testing.assert_array_equal(episode.chain_visible[:, 0], expected.visible.numpy())
    np.testing.assert_allclose(episode.chains[4, 0, -1], keypoints[4, 3:5], atol=1e-4)  # keypoint 2 is not annotated


def test_missing_options_and_fields_are_named(dataset, tmp_path):
    root = dataset[0]
    with pytest.raises(ValueError, match=r"cameras=.*keypoints="):
        import_lerobot(root, tmp_path / "a")
    with pytest.raises(ValueError, match="robot= and joint_map="):
        import_lerobot(root, tmp_path / "a", cameras=robot_options()["cameras"])
    with pytest.raises(SourceFormatError, match=r"data/chunk-000/file-000\.parquet: missing key 'observation\.joints'"):
        import_lerobot(root, tmp_path / "a", state_key="observation.joints", **robot_options())
    broken = tmp_path / "broken"
    (broken / "meta").mkdir(parents=True)
    info = json.loads((root / "meta/info.json").read_text())
    del info["fps"]
    (broken / "meta/info.json").write_text(json.dumps(info))
    with pytest.raises(SourceFormatError, match=r"info\.json: missing key 'fps'"):
        import_lerobot(broken, tmp_path / "b", **robot_options())
