"""What every importer shares: errors that name the source file and field (a tool's cut to a readable length),
the resumable write loop, joint vectors by name, and the chain of an episode rendered through vkt_chain (never a
projection of our own).

Resuming: an importer lists its source episodes in a fixed order (sorted paths, annotation order), each with a
source id that is stored as `metadata["source"]`. A second call skips the `finished_episodes(out_dir)` already
written, after checking that the last of them came from the same source id, so a folder of another dataset is
never appended to by mistake.
"""

from __future__ import annotations

import json
import logging
import pickle
import zipfile
from collections.abc import Callable, Iterator, Mapping, Sequence
from contextlib import contextmanager
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import h5py
import numpy as np
import torch
from PIL import Image
from tqdm import tqdm

from vkt_chain import Camera, KinematicChain, RobotModel, project_points
from vkt_data.episode import Episode
from vkt_data.store import finished_episodes, write_episode

log = logging.getLogger(__name__)


class SourceFormatError(ValueError):
    """A source file that lacks a field, or holds one of the wrong shape or type."""


def tool_message(error: BaseException | str, limit: int = 300) -> str:
    """A tool's error on one line of at most `limit` characters, its start and its end: ffmpeg puts its whole
    banner (some 3,000 characters) between imageio's headline and its own last lines, which say what is wrong."""
    flat = " ".join(str(error).split())
    if len(flat) <= limit:
        return flat
    head = limit // 3
    return f"{flat[:head]} ... {flat[-(limit - head - 5) :]}"


def require_file(path: Path, what: str) -> Path:
    if not Path(path).is_file():
        raise FileNotFoundError(f"{what} not found: {path}")
    return Path(path)


@contextmanager
def reading(path: Path, what: str) -> Iterator[None]:
    """A library's error while reading `path` (a truncated archive, a file of another format, broken JSON) as a
    SourceFormatError naming the file and what it should be (the error capped by tool_message); a missing file
    stays a FileNotFoundError."""
    try:
        yield
    except (SourceFormatError, FileNotFoundError):
        raise
    except (OSError, ValueError, EOFError, zipfile.BadZipFile, pickle.UnpicklingError) as err:
        raise SourceFormatError(f"{path}: not a readable {what}: {tool_message(err)}") from err


def field(container: Any, key: str, source: Path | str) -> Any:
    """`container[key]` (a dict, an npz file, an HDF5 group), or an error naming the source file and the key."""
    try:
        return container[key]
    except (KeyError, IndexError, TypeError) as err:
        try:
            known = f"; it has {sorted(map(str, container.keys()))}"
        except AttributeError:
            known = ""
        raise SourceFormatError(f"{source}: missing key {key!r}{known}") from err


def check_shape(array: Any, expected: Sequence[int | None], source: Path | str, key: str) -> np.ndarray:
    """`array` as numpy, or an error naming the file and field with the expected and the actual shape (None in
    `expected` matches any size)."""
    array = np.asarray(array)
    fits = array.ndim == len(expected) and all(e is None or e == s for e, s in zip(expected, array.shape, strict=True))
    if not fits:
        shown = "(" + ", ".join("*" if e is None else str(e) for e in expected) + ")"
        raise SourceFormatError(f"{source}: {key} has shape {tuple(array.shape)}; expected {shown}")
    return array


def read_rgb(path: Path) -> np.ndarray:
    """An image file as (H, W, 3) uint8."""
    require_file(path, "image")
    with Image.open(path) as image:
        return np.asarray(image.convert("RGB"), dtype=np.uint8)


def joint_matrix(robot: RobotModel, columns: Mapping[str, np.ndarray]) -> np.ndarray:
    """Joint positions (S, J) in `robot.joint_names` order from one (S,) column per joint name."""
    unknown = sorted(set(columns) - set(robot.joint_names))
    missing = [j for j in robot.joint_names if j not in columns]
    if unknown or missing:
        raise ValueError(
            f"robot {robot.name!r}: joint mapping names unknown joints {unknown} and misses {missing}; "
            f"the robot has {list(robot.joint_names)}"
        )
    return np.stack([np.asarray(columns[j], dtype=np.float64) for j in robot.joint_names], axis=-1)


def camera_in_base(camera: Camera, world_from_base: np.ndarray) -> Camera:
    """The same camera with extrinsics taken from the robot's base frame: x_cam = E_world @ world_from_base @ x_base.
    Forward kinematics is in the robot model's root frame, so stored cameras are too."""
    E = np.asarray(camera.world_to_camera) @ np.asarray(world_from_base, dtype=np.float64)
    return Camera(camera.intrinsics, E, camera.width, camera.height, camera.name)


@dataclass(frozen=True)
class ChainArrays:
    """The per-step camera and chain fields of an Episode."""

    intrinsics: np.ndarray  # (S, C, 3, 3)
    world_to_camera: np.ndarray  # (S, C, 4, 4)
    chains: np.ndarray  # (S, C, N, 2) float32 pixels
    chain_visible: np.ndarray  # (S, C, N) bool


def render_episode_chain(
    chain: KinematicChain, q: np.ndarray, cameras: Sequence[Sequence[Camera]], n_points: int
) -> ChainArrays:
    """The chain of every step in every camera: `cameras[s]` are step s's cameras (wrist cameras move)."""
    if len(cameras) != len(q):
        raise ValueError(f"got cameras for {len(cameras)} steps and joint positions for {len(q)}")
    points = chain.points_3d(torch.as_tensor(q, dtype=torch.float64), n_points=n_points)  # (S, N, 3)
    projected = [project_points(points[s], list(cameras[s])) for s in range(len(q))]  # each (C, N, 2)
    return ChainArrays(
        intrinsics=np.stack([[c.intrinsics for c in step] for step in cameras]),
        world_to_camera=np.stack([[c.world_to_camera for c in step] for step in cameras]),
        chains=torch.stack([p.pixels for p in projected]).numpy().astype(np.float32),
        chain_visible=torch.stack([p.visible for p in projected]).numpy(),
    )


def write_episodes(
    out_dir: str | Path, source_ids: Sequence[str], load: Callable[[int], Episode], description: str
) -> int:
    """Write episode i = load(i) as out_dir/episode_<i>.h5 for every source not yet finished; returns how many
    were written. `source_ids[i]` must equal the loaded episode's metadata["source"]."""
    out_dir = Path(out_dir)
    done = finished_episodes(out_dir)
    if done > len(source_ids):
        raise ValueError(
            f"{out_dir} already holds {done} episodes but the source has only {len(source_ids)}: "
            "it belongs to another dataset; choose an empty folder"
        )
    if done:
        _check_same_source(out_dir, done - 1, source_ids[done - 1])
        log.info("%s: %d of %d episodes already in %s, resuming", description, done, len(source_ids), out_dir)
    written = 0
    with tqdm(total=len(source_ids), initial=done, desc=description, unit="episode") as progress:
        for index in range(done, len(source_ids)):
            episode = load(index)
            if episode.metadata.get("source") != source_ids[index]:
                raise RuntimeError(
                    f"episode {index} carries source {episode.metadata.get('source')!r}, expected {source_ids[index]!r}"
                )
            write_episode(out_dir, index, episode)
            written += 1
            progress.update()
    log.info("%s: wrote %d episodes to %s", description, written, out_dir)
    return written


def _check_same_source(out_dir: Path, index: int, expected: str) -> None:
    path = out_dir / f"episode_{index:06d}.h5"
    with h5py.File(path, "r") as f:
        source = json.loads(f.attrs.get("metadata", "{}")).get("source")
    if source != expected:
        raise ValueError(
            f"{path} was imported from {source!r}, but this source's episode {index} is {expected!r}: "
            "the folder holds another dataset (or another ordering); choose an empty folder"
        )
