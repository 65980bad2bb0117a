"""LeRobot importer: a tiny LeRobotDataset v3.0 (two episodes in one parquet file and one mp4, episodes listed out of
order, the second spanning two tasks), imported with a robot and cameras, and with keypoints."""

from __future__ import annotations

import json
import os
import shutil
import subprocess

import imageio_ffmpeg
import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq
import pytest
import torch

from helpers.lerobot_v3 import EDGES, FRAMES, KEY, SIZE, frame_image, robot_options, write_lerobot_dataset
from vkt_chain import KeypointChain, load_robot_spec, render_chain
from vkt_data.episode import Segment
from vkt_data.importers import LeRobotKeypoints, SourceFormatError, import_dataset, import_lerobot
from vkt_data.store import EpisodeStore


@pytest.fixture(scope="module")
def dataset(tmp_path_factory):
    root = tmp_path_factory.mktemp("lerobot") / "panda_reach"
    state, keypoints = write_lerobot_dataset(root)
    return root, state, keypoints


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


def test_a_dataset_recorded_without_videos_imports_its_parquet_images(tmp_path):
    root = tmp_path / "panda_reach_images"
    state, _ = write_lerobot_dataset(root, videos=False)
    assert not (root / "videos").exists()
    assert import_lerobot(root, tmp_path / "out", n_points=40, **robot_options()) == 2
    store = EpisodeStore(tmp_path / "out")
    for index in range(2):
        episode = store.episode(index)
        np.testing.assert_array_equal(episode.images["front"], [frame_image(index * FRAMES + t) for t in range(FRAMES)])
        np.testing.assert_array_equal(episode.actions, state[index * FRAMES :][:FRAMES] + np.float32(0.01))
        assert episode.chain_visible.mean() > 0.8
    assert store.episode(1).segments[1] == Segment(4, 10, "lift the cup", "lift the cup")


def test_an_image_column_without_images_is_named(tmp_path):
    root = tmp_path / "broken_images"
    write_lerobot_dataset(root, videos=False)
    data = root / "data/chunk-000/file-000.parquet"
    table = pq.read_table(data)
    cells = table[KEY].to_pylist()
    for damage, message in (
        ({"bytes": b"not a png", "path": "frame-000003.png"}, r"of frame 3 is not an image \(cannot identify image"),
        ({"bytes": None, "path": "/home/me/frame-000003.png"}, r"of frame 3 holds no image bytes \(got \{'bytes'"),
    ):
        damaged = table.set_column(table.schema.get_field_index(KEY), KEY, pa.array([*cells[:3], damage, *cells[4:]]))
        pq.write_table(damaged, data)
        with pytest.raises(SourceFormatError, match=rf"file-000\.parquet: observation\.images\.front {message}"):
            import_lerobot(root, tmp_path / "out", n_points=10, **robot_options())


# the data file's image column rewritten by Hugging Face datasets, LeRobot's parquet writer: its Image feature,
# the bytes embedded (datasets.table.embed_table_storage) as LeRobot's writer embeds them
HF_REWRITE = """
import io, sys
import datasets, pyarrow.parquet as pq
from datasets.table import embed_table_storage
from PIL import Image
path, key = sys.argv[1:]
rows = pq.read_table(path).to_pydict()
rows[key] = [Image.open(io.BytesIO(cell["bytes"])) for cell in rows[key]]
features = datasets.Features({**datasets.Features.from_arrow_schema(pq.read_schema(path)), key: datasets.Image()})
written = datasets.Dataset.from_dict(rows, features=features).with_format("arrow")
written.map(embed_table_storage, batched=False).to_parquet(path)
"""
HF_PYTHON = os.environ.get("VKT_HF_DATASETS_PYTHON")


@pytest.mark.skipif(not HF_PYTHON, reason="opt-in: VKT_HF_DATASETS_PYTHON names a Python with Hugging Face datasets")
def test_image_columns_as_hugging_face_datasets_writes_them_import(tmp_path):
    root = tmp_path / "panda_reach_images"
    write_lerobot_dataset(root, videos=False)
    data = root / "data/chunk-000/file-000.parquet"
    subprocess.run([HF_PYTHON, "-c", HF_REWRITE, str(data), KEY], check=True)
    assert b"huggingface" in pq.read_schema(data).metadata  # datasets' own schema: the column is its Image
    assert import_lerobot(root, tmp_path / "out", n_points=10, **robot_options()) == 2
    images = EpisodeStore(tmp_path / "out").episode(1).images["front"]
    np.testing.assert_array_equal(images, [frame_image(FRAMES + t) for t in range(FRAMES)])


def test_missing_options_and_fields_are_named(dataset, tmp_path):
    root = dataset[0]
    with pytest.raises(ValueError, match=r"cameras=.*keypoints="):
        import_lerobot(root, tmp_path / "a")
    with pytest.raises(ValueError, match="robot= and joint_map="):
        import_lerobot(root, tmp_path / "a", cameras=robot_options()["cameras"])
    with pytest.raises(SourceFormatError, match=r"data/chunk-000/file-000\.parquet: missing key 'observation\.joints'"):
        import_lerobot(root, tmp_path / "a", state_key="observation.joints", **robot_options())
    not_pictures = LeRobotKeypoints(edges=EDGES, columns={"observation.state": "observation.keypoints"})
    with pytest.raises(
        SourceFormatError, match=r"feature 'observation\.state' has dtype 'float32'; expected 'video' or"
    ):
        import_lerobot(root, tmp_path / "a", keypoints=not_pictures)
    broken = tmp_path / "broken"
    (broken / "meta").mkdir(parents=True)
    info = json.loads((root / "meta/info.json").read_text())
    del info["fps"]
    (broken / "meta/info.json").write_text(json.dumps(info))
    with pytest.raises(SourceFormatError, match=r"info\.json: missing key 'fps'"):
        import_lerobot(broken, tmp_path / "b", **robot_options())


# --- the videos as ffmpeg reads them ----------------------------------------------------------------------------
KEYPOINT_OPTIONS = {"keypoints": LeRobotKeypoints(edges=EDGES, columns={KEY: "observation.keypoints"})}


def test_videos_are_read_with_nostdin_to_the_same_frames(dataset, tmp_path, monkeypatch):
    """ffmpeg's interactive prompt can split the stderr line imageio-ffmpeg parses; -nostdin stops it."""
    root = dataset[0]
    mp4 = str(root / f"videos/{KEY}/chunk-000/file-000.mp4")
    without = np.stack([np.frombuffer(f, np.uint8) for f in list(imageio_ffmpeg.read_frames(mp4))[1:]])
    calls = []
    read_frames = imageio_ffmpeg.read_frames
    monkeypatch.setattr(imageio_ffmpeg, "read_frames", lambda *a, **kw: calls.append(kw) or read_frames(*a, **kw))
    assert import_lerobot(root, tmp_path, n_points=10, **KEYPOINT_OPTIONS) == 2
    assert calls and all("-nostdin" in kw.get("input_params", []) for kw in calls)
    store = EpisodeStore(tmp_path)
    imported = np.concatenate([store.episode(i).images["front"] for i in range(2)])
    np.testing.assert_array_equal(imported.reshape(len(without), -1), without)


def test_a_video_ffmpeg_fails_to_open_is_tried_once_more(dataset, tmp_path, monkeypatch, caplog):
    banner = "Could not load meta information\n=== stderr ===\nffmpeg version n9 " + "--enable-lib " * 250
    read_frames, calls = imageio_ffmpeg.read_frames, []

    def first_open_fails(*args, **kwargs):
        calls.append(args[0])
        if len(calls) == 1:
            raise OSError(banner)  # as imageio-ffmpeg raises it at the first next()
        yield from read_frames(*args, **kwargs)

    monkeypatch.setattr(imageio_ffmpeg, "read_frames", first_open_fails)
    assert import_lerobot(dataset[0], tmp_path, n_points=10, **KEYPOINT_OPTIONS) == 2
    assert len(calls) == 2 and calls[0] == calls[1]
    (warning,) = [r.getMessage() for r in caplog.records if "trying again" in r.getMessage()]
    assert warning.startswith(f"{calls[0]}: ffmpeg cannot open it (Could not load meta information")
    assert len(warning) < len(calls[0]) + 350  # the banner cut: 300 characters of it at most


def test_a_video_ffmpeg_stops_in_is_named_in_a_readable_line(dataset, tmp_path, monkeypatch):
    read_frames = imageio_ffmpeg.read_frames

    def stops_after_the_header(*args, **kwargs):
        frames = read_frames(*args, **kwargs)
        yield next(frames)  # the header; imageio-ffmpeg raises so when ffmpeg's output ends inside a frame
        frames.close()
        raise RuntimeError("Could not read frame 1:\n=== stderr ===\nffmpeg version n9 " + "--enable-lib " * 250)

    monkeypatch.setattr(imageio_ffmpeg, "read_frames", stops_after_the_header)
    with pytest.raises(SourceFormatError) as error:
        import_lerobot(dataset[0], tmp_path, n_points=10, **KEYPOINT_OPTIONS)
    mp4 = str(dataset[0] / f"videos/{KEY}/chunk-000/file-000.mp4")
    assert str(error.value).startswith(f"{mp4}: ffmpeg stopped (Could not read frame 1: === stderr === ffmpeg")
    assert len(str(error.value)) < len(mp4) + 330


def test_a_broken_video_is_named_in_a_readable_line(dataset, tmp_path):
    root = tmp_path / "truncated"
    shutil.copytree(dataset[0], root)
    mp4 = root / f"videos/{KEY}/chunk-000/file-000.mp4"
    mp4.write_bytes(mp4.read_bytes()[:1500])  # a recording cut off before its index (moov atom) was written
    with pytest.raises(SourceFormatError) as error:
        import_lerobot(root, tmp_path / "out", n_points=10, **KEYPOINT_OPTIONS)
    message = str(error.value)
    assert message.startswith(f"{mp4}: ffmpeg cannot open it (Could not load meta information: ")
    assert message.endswith("Error opening input files: Invalid data found when processing input), 2 times")
    assert "\n" not in message and len(message) < 2 * len(str(mp4)) + 350  # ffmpeg's banner: some 2,900 characters


def test_a_truncated_info_json_is_named(dataset, tmp_path):
    broken = tmp_path / "broken"
    (broken / "meta").mkdir(parents=True)
    (broken / "meta/info.json").write_text((dataset[0] / "meta/info.json").read_text()[:40])
    with pytest.raises(SourceFormatError, match=rf"^{broken}/meta/info\.json: not a readable LeRobot info\.json "):
        import_lerobot(broken, tmp_path / "out", **robot_options())
