"""Keypoint-annotated videos (Open-X style data with no robot model): our annotation format, one folder per video.

    <root>/<video>/annotation.json
    <root>/<video>/frames/000000.png, ...

annotation.json, version 1 (every field required unless marked optional):
    {
      "dataset": "bridge",                      # the Open-X dataset; the episode's env is "openx/<dataset>"
      "instruction": "put the spoon in the pot",
      "task": "put_spoon_in_pot",               # optional, default: the instruction
      "camera": "image",                        # optional, default "image": the view's name
      "keypoint_names": ["base", "shoulder", "elbow", "wrist", "finger_left", "finger_right"],
      "edges": [[0, 1], [1, 2], [2, 3], [3, 4], [3, 5]],   # links between keypoints, by index
      "frames": [                               # the annotated frames, in time order: one episode step each
        {"image": "frames/000000.png",          # relative to annotation.json's folder; all frames one size
         "keypoints": [[u, v, visible], ...],   # one per keypoint_names entry
         "action": [0.1, 0.0, ...]},            # optional: in every frame with one length, or in none
        ...
      ]
    }
u and v are pixels in vkt_chain's convention: u counts columns to the right and v rows down, and the centre of the
top-left pixel is (0, 0). visible is 1 for an annotated keypoint and 0 for one that is not annotated (occluded,
out of frame); links touching it get no points. The chain is vkt_chain's KeypointChain: n_points spread
uniformly along the visible links, in pixels. There is no robot and no camera model: joint_positions are (S, 0),
intrinsics and world_to_camera are identity matrices (unknown, not a calibration), actions (S, 0) without
"action".
"""

from __future__ import annotations

import json
import shutil
from collections.abc import Sequence
from pathlib import Path

import numpy as np
import torch
from PIL import Image

from vkt_chain import KeypointChain
from vkt_core.records import write_record
from vkt_data.episode import Episode
from vkt_data.importers.common import (
    ChainArrays,
    SourceFormatError,
    check_shape,
    field,
    read_rgb,
    require_file,
    write_episodes,
)

ANNOTATION = "annotation.json"


def keypoint_chain_arrays(
    edges: Sequence[Sequence[int]], keypoints: np.ndarray, visible: np.ndarray, width: int, height: int, n_points: int
) -> ChainArrays:
    """Chains (S, C, N, 2) from keypoints (S, C, K, 2) with visibility (S, C, K); unknown (identity) cameras."""
    steps, views, count = keypoints.shape[:3]
    chain = KeypointChain(tuple((int(a), int(b)) for a, b in edges), count)
    points = chain.render(
        torch.as_tensor(keypoints, dtype=torch.float64),
        width,
        height,
        keypoint_visible=torch.as_tensor(visible, dtype=torch.bool),
        n_points=n_points,
    )
    return ChainArrays(
        intrinsics=np.broadcast_to(np.eye(3), (steps, views, 3, 3)).copy(),
        world_to_camera=np.broadcast_to(np.eye(4), (steps, views, 4, 4)).copy(),
        chains=points.pixels.numpy().astype(np.float32),
        chain_visible=points.visible.numpy(),
    )


def import_keypoints(source: str | Path, out_dir: str | Path, n_points: int = 100, env_prefix: str = "openx") -> int:
    """Import every folder holding annotation.json below `source`; returns episodes written (resumes)."""
    root = Path(source)
    if not root.is_dir():
        raise FileNotFoundError(f"keypoint annotation folder not found: {root}")
    files = sorted(root.rglob(ANNOTATION))
    if not files:
        raise FileNotFoundError(f"no {ANNOTATION} below {root}")
    ids = [root.name if p.parent == root else p.parent.relative_to(root).as_posix() for p in files]

    def load(i: int) -> Episode:
        path = files[i]
        annotation = read_annotation(path)
        frames = annotation["frames"]
        camera = str(annotation.get("camera", "image"))
        pictures = [read_rgb(path.parent / str(field(f, "image", path))) for f in frames]
        if len({p.shape for p in pictures}) > 1:
            raise SourceFormatError(f"{path}: frame images differ in size: {sorted({p.shape for p in pictures})}")
        images = np.stack(pictures)
        height, width = images.shape[1:3]
        names = [str(n) for n in field(annotation, "keypoint_names", path)]
        marks = np.stack(
            [
                check_shape(
                    np.asarray(field(f, "keypoints", path), dtype=np.float64),
                    (len(names), 3),
                    path,
                    f"frames[{s}].keypoints",
                )
                for s, f in enumerate(frames)
            ]
        )  # (S, K, 3)
        if not np.isfinite(marks).all():
            s, k = np.argwhere(~np.isfinite(marks).all(-1))[0]
            raise SourceFormatError(
                f"{path}: frames[{s}].keypoints[{k}] is {marks[s, k].tolist()}: expected finite u, v and visible "
                "(an unannotated keypoint is visible 0 with any finite u and v)"
            )
        arrays = keypoint_chain_arrays(
            annotation["edges"], marks[:, None, :, :2], marks[:, None, :, 2] > 0.5, width, height, n_points
        )
        instruction = str(field(annotation, "instruction", path))
        return Episode(
            env=f"{env_prefix}/{field(annotation, 'dataset', path)}",
            robot="",
            task=str(annotation.get("task", instruction)),
            instruction=instruction,
            camera_names=(camera,),
            images={camera: images},
            joint_positions=np.zeros((len(frames), 0)),
            actions=read_actions(frames, path),
            metadata={"source": ids[i], "keypoint_names": json.dumps(names)},
            **vars(arrays),
        )

    return write_episodes(out_dir, ids, load, f"keypoints {root.name}")


def write_annotation(
    folder: str | Path,
    *,
    dataset: str,
    instruction: str,
    keypoint_names: Sequence[str],
    edges: Sequence[Sequence[int]],
    images: np.ndarray,
    keypoints: np.ndarray,
    visible: np.ndarray,
    actions: np.ndarray | None = None,
    task: str | None = None,
    camera: str = "image",
) -> Path:
    """Write one annotated video in this format: images (S, H, W, 3) uint8, keypoints (S, K, 2) pixels, visible
    (S, K), actions (S, A) or None. The folder appears whole or not at all (written beside it, then renamed)."""
    folder = Path(folder)
    steps, count = len(images), len(keypoint_names)
    if images.ndim != 4 or images.shape[-1] != 3 or images.dtype != np.uint8:
        raise ValueError(f"{folder}: images must be (S, H, W, 3) uint8, got {images.shape} {images.dtype}")
    if keypoints.shape != (steps, count, 2) or visible.shape != (steps, count):
        raise ValueError(
            f"{folder}: keypoints must be ({steps}, {count}, 2) and visible ({steps}, {count}), "
            f"got {keypoints.shape} and {visible.shape}"
        )
    if actions is not None and len(actions) != steps:
        raise ValueError(f"{folder}: {len(actions)} actions for {steps} frames")
    tmp = folder.with_name(f".{folder.name}.tmp")
    shutil.rmtree(tmp, ignore_errors=True)
    frames = []
    for s in range(steps):
        marks = np.concatenate([keypoints[s], visible[s, :, None]], axis=-1).astype(float)
        frame = {"image": f"frames/{s:06d}.png", "keypoints": marks.round(3).tolist()}
        if actions is not None:
            frame["action"] = np.asarray(actions[s], dtype=float).tolist()
        frames.append(frame)
    annotation = {
        "dataset": dataset,
        "instruction": instruction,
        "task": task or instruction,
        "camera": camera,
        "keypoint_names": list(keypoint_names),
        "edges": [[int(a), int(b)] for a, b in edges],
        "frames": frames,
    }
    write_record(tmp / ANNOTATION, annotation, indent=None)  # a NaN refused before any file: read_annotation would
    (tmp / "frames").mkdir()
    for s, frame in enumerate(frames):
        Image.fromarray(images[s]).save(tmp / frame["image"])
    shutil.rmtree(folder, ignore_errors=True)
    tmp.rename(folder)
    return folder


def read_annotation(path: Path) -> dict:
    require_file(path, "keypoint annotation")
    try:
        annotation = json.loads(path.read_text())
    except json.JSONDecodeError as err:
        raise SourceFormatError(f"{path}: not valid JSON: {err}") from err
    if not isinstance(annotation, dict):
        raise SourceFormatError(f"{path}: expected an object of fields, got {type(annotation).__name__}")
    frames = field(annotation, "frames", path)
    if not isinstance(frames, list) or not frames:
        raise SourceFormatError(f"{path}: 'frames' must be a non-empty list")
    edges = check_shape(np.asarray(field(annotation, "edges", path)), (None, 2), path, "edges")
    count = len(field(annotation, "keypoint_names", path))
    if edges.size == 0 or edges.min() < 0 or edges.max() >= count:
        raise SourceFormatError(f"{path}: 'edges' must be non-empty pairs of keypoint indices in [0, {count})")
    return annotation


def read_actions(frames: list[dict], path: Path) -> np.ndarray:
    has = [isinstance(f, dict) and "action" in f for f in frames]
    if not any(has):
        return np.zeros((len(frames), 0), dtype=np.float32)
    if not all(has):
        raise SourceFormatError(f"{path}: frame {has.index(False)} has no 'action' while others do")
    actions = [np.asarray(f["action"], dtype=np.float32).reshape(-1) for f in frames]
    if len({len(a) for a in actions}) > 1:
        raise SourceFormatError(f"{path}: frames' actions differ in length: {sorted({len(a) for a in actions})}")
    return np.stack(actions)
