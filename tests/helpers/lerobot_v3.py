"""A tiny LeRobotDataset v3.0 as LeRobot lays one out: meta/info.json, meta/tasks.parquet, meta/episodes/ and data/
parquet files, one mp4 per video key. Two episodes of a Panda share one parquet file and one mp4, meta/episodes
lists them out of order, and the second spans two tasks; a data column holds 2D keypoints. Written with
`videos=False`, as LeRobot records with `use_videos=False`: the camera is an image feature, each frame's PNG in its
row of the data file (Hugging Face datasets' Image struct {bytes, path}), and there is no mp4. The LeRobot
importer's tests (test_import_lerobot.py) and the import stage's (tests/pipeline/test_import_stage.py) read it."""

from __future__ import annotations

import io
import json
from pathlib import Path

import imageio_ffmpeg
import numpy as np
import pandas as pd
import pyarrow as pa
import pyarrow.parquet as pq
from PIL import Image

from vkt_chain import Camera, load_robot_spec

FPS, FRAMES, SIZE = 10, 10, 64
KEY = "observation.images.front"
EDGES = ((0, 1), (1, 2))
VIDEO_PATH = "videos/{video_key}/chunk-{chunk_index:03d}/file-{file_index:03d}.mp4"


def frame_image(k: int) -> np.ndarray:
    """Frame k of the mp4: a flat colour unique to k and a bright square whose position moves with k."""
    image = np.empty((SIZE, SIZE, 3), np.uint8)
    image[:] = (20 + 11 * k, 230 - 9 * k, (60 + 37 * k) % 200)
    image[8 + 2 * k : 24 + 2 * k, 8:24] = 255
    return image


def png(image: np.ndarray) -> bytes:
    buffer = io.BytesIO()
    Image.fromarray(image).save(buffer, format="PNG")
    return buffer.getvalue()


def write_lerobot_dataset(root: Path, videos: bool = True) -> tuple[np.ndarray, np.ndarray]:
    """The dataset in the folder `root`; returns the Panda's states (20, 8) and the keypoint column (20, 9)."""
    for folder in ("meta/episodes/chunk-000", "data/chunk-000", *([f"videos/{KEY}/chunk-000"] if videos else [])):
        (root / folder).mkdir(parents=True)
    features = {
        "observation.state": {"dtype": "float32", "shape": [8]},
        "action": {"dtype": "float32", "shape": [8]},
        KEY: {
            "dtype": "video" if videos else "image",
            "shape": [SIZE, SIZE, 3],
            "names": ["height", "width", "channels"],
        },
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
                "video_path": VIDEO_PATH if videos else None,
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
    pictures = [{"bytes": png(frame_image(k)), "path": f"frame-{k:06d}.png"} for k in range(2 * FRAMES)]
    table = pa.table(
        {
            **({} if videos else {KEY: pictures}),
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
    video = {
        f"videos/{KEY}/chunk_index": [0, 0],
        f"videos/{KEY}/file_index": [0, 0],
        f"videos/{KEY}/from_timestamp": [FRAMES / FPS, 0.0],
        f"videos/{KEY}/to_timestamp": [2 * FRAMES / FPS, FRAMES / FPS],
    }
    episodes = pa.table(
        {
            "episode_index": [1, 0],
            "tasks": [["lift the cup", "reach the cup"], ["reach the cup"]],
            "length": [FRAMES] * 2,
            "data/chunk_index": [0, 0],
            "data/file_index": [0, 0],
            "dataset_from_index": [FRAMES, 0],
            "dataset_to_index": [2 * FRAMES, FRAMES],
            **(video if videos else {}),
            "stats/action/mean": [[0.0] * 8, [0.0] * 8],
        }
    )
    pq.write_table(episodes, root / "meta/episodes/chunk-000/file-000.parquet")
    if videos:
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
    return state, keypoints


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


def plain_options() -> dict:
    """robot_options() as YAML writes them: the camera by its fields."""
    camera = front_camera()
    fields = {"intrinsics": camera.intrinsics.tolist(), "world_to_camera": camera.world_to_camera.tolist()}
    return {**robot_options(), "cameras": {KEY: {**fields, "width": SIZE, "height": SIZE}}}
