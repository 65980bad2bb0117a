"""Videos in the keypoint format (docs/your-data.md): per video a folder of PNG frames and an annotation.json with
2D keypoints along a chain's edges. The keypoint importer's tests (test_import_keypoints.py) and the pipeline's
import-and-train test (tests/pipeline) read them."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
from PIL import Image

WIDTH, HEIGHT = 64, 48  # not square, so u and v cannot be swapped unnoticed
EDGES = [[0, 1], [1, 2], [1, 3]]
NAMES = ["base", "elbow", "finger_left", "finger_right"]


def write_video(folder, keypoints: np.ndarray, actions: np.ndarray | None, dataset: str = "bridge") -> None:
    (folder / "frames").mkdir(parents=True)
    frames = []
    for s, marks in enumerate(keypoints):
        Image.fromarray(np.full((HEIGHT, WIDTH, 3), 10 * s, np.uint8)).save(folder / f"frames/{s:06d}.png")
        frame = {"image": f"frames/{s:06d}.png", "keypoints": marks.tolist()}
        if actions is not None:
            frame["action"] = actions[s].tolist()
        frames.append(frame)
    annotation = {
        "dataset": dataset,
        "instruction": "put the spoon in the pot",
        "keypoint_names": NAMES,
        "edges": EDGES,
        "frames": frames,
    }
    (folder / "annotation.json").write_text(json.dumps(annotation))


def write_videos(root: Path, actions: np.ndarray | None) -> np.ndarray:
    """Two videos in the folder `root`: bridge_0001, three frames (with `actions` (3, A), if given), and bridge_0002,
    its first two frames without actions; returns their keypoints (3, 4, 3): u, v and whether it is annotated."""
    base = np.array([[10.0, 40.0, 1], [30.0, 20.0, 1], [50.0, 12.0, 1], [52.0, 26.0, 1]])
    keypoints = np.stack([base + np.array([s, -s, 0]) for s in range(3)])
    keypoints[1, 3, 2] = 0  # finger_right not annotated in frame 1
    write_video(root / "bridge_0001", keypoints, actions)
    write_video(root / "bridge_0002", keypoints[:2], None)
    return keypoints
