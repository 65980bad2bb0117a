"""The episode store: one on-disk format for every environment, recorder and importer.

A dataset is a folder; each episode is one HDF5 file in it (`episode_000042.h5`), written to a temporary file
and renamed, so a killed `prepare` leaves only whole episodes and resumes by appending the missing ones. (One HDF5
file per dataset, as robomimic does, cannot survive a kill in the middle of a write: HDF5 is not crash-safe.)

Per episode file: images per camera `(S, H, W, 3)` uint8, chunked one frame per chunk and compressed (random
access to a step reads one chunk per view); `joint_positions`, `actions`, `intrinsics`, `world_to_camera`,
`chains`, `chain_visible`; attributes `schema_version`, `env`, `robot`, `task`, `instruction`, `camera_names`,
`segments` and `metadata` (JSON). Opening validates the schema and names the file and field that are wrong.
"""

from __future__ import annotations

import json
import os
import re
import tempfile
from collections.abc import Iterator
from pathlib import Path

import h5py
import numpy as np

from vkt_data.episode import Episode, Segment

SCHEMA_VERSION = 1
ARRAYS = ("joint_positions", "actions", "intrinsics", "world_to_camera", "chains", "chain_visible")
ATTRIBUTES = ("schema_version", "env", "robot", "task", "instruction", "camera_names", "segments", "metadata")
_EPISODE = re.compile(r"episode_(\d{6})\.h5")


class CorruptDataset(ValueError):
    """A dataset file that cannot be read, or misses a field the schema requires."""


class EpisodeStore:
    """The episodes of one dataset folder, in index order; validated on open, then read lazily (an episode's file
    is opened on its first use and kept open)."""

    def __init__(self, root: str | Path):
        self.root = Path(root)
        if not self.root.is_dir():
            raise FileNotFoundError(f"dataset folder not found: {self.root}")
        self.paths = sorted(p for p in self.root.iterdir() if _EPISODE.fullmatch(p.name))
        self._files: dict[int, h5py.File] = {}
        for index in range(len(self.paths)):
            self._validate(index)

    def __len__(self) -> int:
        return len(self.paths)

    def __iter__(self) -> Iterator[Episode]:
        return (self.episode(i) for i in range(len(self)))

    # --- reading ------------------------------------------------------------------------------------------
    def file(self, index: int) -> h5py.File:
        if index not in self._files:
            path = self.paths[index]
            try:
                self._files[index] = h5py.File(path, "r")
            except OSError as err:
                raise CorruptDataset(f"corrupt episode file {path}: {err}") from err
        return self._files[index]

    def attributes(self, index: int) -> dict:
        f = self.file(index)
        return {
            "env": str(f.attrs["env"]),
            "robot": str(f.attrs["robot"]),
            "task": str(f.attrs["task"]),
            "instruction": str(f.attrs["instruction"]),
            "camera_names": tuple(json.loads(f.attrs["camera_names"])),
            "segments": tuple(Segment(**s) for s in json.loads(f.attrs["segments"])),
            "metadata": json.loads(f.attrs["metadata"]),
        }

    def array(self, index: int, name: str) -> np.ndarray:
        """A whole per-step array (`actions`, `chains`, ...) of one episode."""
        return self.file(index)[name][()]

    def images(self, index: int, camera: str, steps) -> np.ndarray:
        """Frames of one camera at `steps` (an int or an increasing index array)."""
        return self.file(index)[f"images/{camera}"][steps]

    def episode(self, index: int) -> Episode:
        attrs = self.attributes(index)
        images = {c: self.file(index)[f"images/{c}"][()] for c in attrs["camera_names"]}
        return Episode(images=images, **attrs, **{name: self.array(index, name) for name in ARRAYS})

    def close(self) -> None:
        for f in self._files.values():
            f.close()
        self._files.clear()

    def __getstate__(self) -> dict:  # DataLoader workers reopen their own handles
        return {"root": self.root, "paths": self.paths, "_files": {}}

    # --- validation ---------------------------------------------------------------------------------------
    def _validate(self, index: int) -> None:
        self._check_schema(self.paths[index], self.file(index))
        self._files.pop(index).close()  # reopened on first use: a large dataset must not hold every file open

    @staticmethod
    def _check_schema(path: Path, f: h5py.File) -> None:
        for name in ATTRIBUTES:
            if name not in f.attrs:
                raise CorruptDataset(f"episode file {path}: missing attribute {name!r}")
        version = int(f.attrs["schema_version"])
        if version != SCHEMA_VERSION:
            raise CorruptDataset(f"episode file {path}: schema version {version}, this code reads {SCHEMA_VERSION}")
        cameras = json.loads(f.attrs["camera_names"])
        fields = list(ARRAYS) + [f"images/{c}" for c in cameras]
        for name in fields:
            if name not in f:
                raise CorruptDataset(f"episode file {path}: missing field {name!r}")
        steps = {name: f[name].shape[0] for name in fields}
        if len(set(steps.values())) != 1:
            raise CorruptDataset(f"episode file {path}: fields disagree on the number of steps: {steps}")


def write_episode(root: str | Path, index: int, episode: Episode, compression: int = 4) -> Path:
    """Write `episode` as `root/episode_<index>.h5`, atomically."""
    root = Path(root)
    root.mkdir(parents=True, exist_ok=True)
    path = root / f"episode_{index:06d}.h5"
    fd, tmp = tempfile.mkstemp(dir=root, prefix=f".{path.stem}.", suffix=".h5.tmp")
    os.close(fd)
    try:
        with h5py.File(tmp, "w") as f:
            f.attrs.update(
                schema_version=SCHEMA_VERSION,
                env=episode.env,
                robot=episode.robot,
                task=episode.task,
                instruction=episode.instruction,
                camera_names=json.dumps(list(episode.camera_names)),
                segments=json.dumps([vars(s) for s in episode.segments]),
                metadata=json.dumps(episode.metadata),
            )
            for camera in episode.camera_names:
                frames = episode.images[camera]
                f.create_dataset(
                    f"images/{camera}",
                    data=frames,
                    chunks=(1, *frames.shape[1:]),
                    compression="gzip",
                    compression_opts=compression,
                    shuffle=True,
                )
            for name in ARRAYS:
                data = np.asarray(getattr(episode, name))
                f.create_dataset(name, data=data, chunks=data.shape if data.size else None)
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise
    return path


def finished_episodes(root: str | Path) -> int:
    """How many consecutive episodes (from index 0) a dataset folder already holds: where `prepare` resumes."""
    root = Path(root)
    if not root.is_dir():
        return 0
    present = {int(m.group(1)) for p in root.iterdir() if (m := _EPISODE.fullmatch(p.name))}
    count = 0
    while count in present:
        count += 1
    return count
