"""The episode store: one on-disk format for every environment, recorder and importer.

A dataset is a folder; each episode is one HDF5 file in it (`episode_000042.h5`), written to a temporary file
and renamed, so a killed `prepare` leaves only whole episodes and resumes by appending the missing ones. (One HDF5
file per dataset, as robomimic does, cannot survive a kill in the middle of a write: HDF5 is not crash-safe.)

Per episode file: images per camera `(S, H, W, 3)` uint8, chunked one frame per chunk and compressed (random
access to a step reads one chunk per view); `joint_positions`, `actions`, `intrinsics`, `world_to_camera`,
`chains`, `chain_visible`; attributes `schema_version`, `env`, `robot`, `task`, `instruction`, `camera_names`,
`segments` and `metadata` (JSON). Every dataset but an empty one carries a Fletcher-32 checksum, so damaged
bytes fail the read instead of returning wrong numbers.

Opening validates every file's schema (attributes, fields, shapes that agree with each other, and one layout for
the whole folder: cameras, image size, chain points, action size) and names the file and field that are wrong; a
read that fails later (damaged bytes inside a field) names the file and field too. `check_episode_file` reads a
file whole (`EpisodeStore.is_intact` says yes or no), so `prepare` can record a damaged episode again; and
`write_episode` refuses an episode whose layout differs from the episodes already in its folder.

A store keeps at most `max_open` files open (64 by default; the least recently used is closed when another opens),
so a dataset of thousands of episodes, read by every loader worker, stays under the open-file limit. A process that
reaches the limit all the same gets a `TooManyOpenFiles` naming `ulimit -n`, not a corrupt-file error.
"""

from __future__ import annotations

import errno
import io
import json
import os
import re
import resource
from collections import OrderedDict
from collections.abc import Iterator
from pathlib import Path

import h5py
import numpy as np

from vkt_core.atomic_files import atomic_bytes
from vkt_data.episode import Episode, Segment

SCHEMA_VERSION = 1
ARRAYS = ("joint_positions", "actions", "intrinsics", "world_to_camera", "chains", "chain_visible")
ATTRIBUTES = ("schema_version", "env", "robot", "task", "instruction", "camera_names", "segments", "metadata")
_EPISODE = re.compile(r"episode_(\d{6})\.h5")


# what h5py raises on damaged bytes: OSError (a chunk, a checksum, a header), KeyError (an object header it cannot
# find), ValueError or RuntimeError (metadata it cannot decode)
_READ_ERRORS = (OSError, KeyError, ValueError, RuntimeError)


def _why(err: Exception) -> str:
    return str(err.args[0]) if isinstance(err, KeyError) and err.args else str(err)  # a KeyError quotes its text


class CorruptDataset(ValueError):
    """A dataset file that cannot be read, or misses a field the schema requires."""


class TooManyOpenFiles(OSError):
    """The process reached its limit of open files (EMFILE) while opening an episode file; the file is not at fault."""


class InconsistentDataset(ValueError):
    """An episode whose layout (cameras, image size, chain points, action size) differs from its folder's."""


class EpisodeStore:
    """The episodes of one dataset folder, in index order; validated on open, then read lazily (an episode's file
    is opened on its first use and kept open, at most `max_open` files at a time: the least recently used closes)."""

    def __init__(self, root: str | Path, max_open: int = 64):
        self.root = Path(root)
        if not self.root.is_dir():
            raise FileNotFoundError(f"dataset folder not found: {self.root}")
        if not isinstance(max_open, int) or isinstance(max_open, bool) or max_open < 1:
            raise ValueError(f"EpisodeStore: max_open must be an integer >= 1 (open files at a time), got {max_open!r}")
        self.max_open = max_open
        self.paths = sorted(p for p in self.root.iterdir() if _EPISODE.fullmatch(p.name))
        self._files: OrderedDict[int, h5py.File] = OrderedDict()  # least recently used first
        self._pid = os.getpid()  # the process that opened them: a forked DataLoader worker opens its own
        first: tuple[Path, dict] | None = None
        for index in range(len(self.paths)):
            layout = self._validate(index)
            if first is None:
                first = (self.paths[index], layout)
            else:
                _same_layout(self.paths[index], layout, *first)

    def __len__(self) -> int:
        return len(self.paths)

    def __iter__(self) -> Iterator[Episode]:
        return (self.episode(i) for i in range(len(self)))

    # --- reading ------------------------------------------------------------------------------------------
    def file(self, index: int) -> h5py.File:
        """The open file of episode `index`; valid until `max_open` other episodes have been opened after it."""
        if self._pid != os.getpid():  # forked: the parent's handles are the parent's
            self.close()
            self._pid = os.getpid()
        if index in self._files:
            self._files.move_to_end(index)
        else:
            while len(self._files) >= self.max_open:
                self._files.popitem(last=False)[1].close()
            self._files[index] = _open(self.paths[index])
        return self._files[index]

    def attributes(self, index: int) -> dict:
        return _attributes(self.paths[index], self.file(index))

    def array(self, index: int, name: str) -> np.ndarray:
        """A whole per-step array (`actions`, `chains`, ...) of one episode."""
        return _read(self.paths[index], self.file(index), name, ())

    def images(self, index: int, camera: str, steps) -> np.ndarray:
        """Frames of one camera at `steps` (an int or an increasing index array)."""
        return _read(self.paths[index], self.file(index), f"images/{camera}", steps)

    def episode(self, index: int) -> Episode:
        return _episode(self.paths[index], self.file(index))

    @staticmethod
    def is_intact(path: str | Path) -> bool:
        """Whether the episode file at `path` reads whole and valid (`check_episode_file`): what `prepare` keeps."""
        try:
            check_episode_file(path)
        except CorruptDataset:
            return False
        return True

    def close(self) -> None:
        for f in self._files.values():
            f.close()
        self._files.clear()

    def __getstate__(self) -> dict:  # DataLoader workers reopen their own handles
        return {"root": self.root, "max_open": self.max_open, "paths": self.paths, "_files": OrderedDict(), "_pid": 0}

    # --- validation ---------------------------------------------------------------------------------------
    def _validate(self, index: int) -> dict:
        try:
            return _check_schema(self.paths[index], self.file(index))
        finally:
            f = self._files.pop(index, None)  # reopened on first use: a large dataset must not hold every file open
            if f is not None:
                f.close()


def _open(path: Path) -> h5py.File:
    """An episode file opened for reading; a CorruptDataset if it is not a readable HDF5 file, a TooManyOpenFiles if
    the process has no file descriptor left."""
    try:
        return h5py.File(path, "r")
    except OSError as err:
        if err.errno == errno.EMFILE:
            soft, hard = resource.getrlimit(resource.RLIMIT_NOFILE)
            raise TooManyOpenFiles(
                errno.EMFILE,
                f"cannot open episode file {path}: this process has reached its limit of open files (soft limit "
                f"{soft}, hard limit {hard}; `ulimit -n`), the file is not corrupt. Raise the limit (`ulimit -n "
                f"{hard}` before the run) or open fewer files at a time (fewer loader workers or stores, "
                "EpisodeStore's max_open)",
            ) from err
        raise CorruptDataset(f"corrupt episode file {path}: {err}") from err


def _attributes(path: Path, f: h5py.File) -> dict:
    try:
        return {
            "env": str(f.attrs["env"]),
            "robot": str(f.attrs["robot"]),
            "task": str(f.attrs["task"]),
            "instruction": str(f.attrs["instruction"]),
            "camera_names": tuple(json.loads(f.attrs["camera_names"])),
            "segments": tuple(Segment(**s) for s in json.loads(f.attrs["segments"])),
            "metadata": json.loads(f.attrs["metadata"]),
        }
    except (*_READ_ERRORS, TypeError) as err:
        raise CorruptDataset(f"corrupt episode file {path}: cannot read its attributes: {_why(err)}") from err


def _read(path: Path, f: h5py.File, name: str, steps) -> np.ndarray:
    try:
        return f[name][steps]
    except (OSError, KeyError, RuntimeError) as err:  # not ValueError: a bad selection is the caller's bug
        if isinstance(err, KeyError) and name not in ARRAYS and not name.startswith("images/"):
            raise  # no field of the schema: the caller's name, not the file, is wrong
        raise CorruptDataset(f"corrupt episode file {path}: cannot read field {name!r}: {_why(err)}") from err


def _episode(path: Path, f: h5py.File) -> Episode:
    attrs = _attributes(path, f)
    images = {c: _read(path, f, f"images/{c}", ()) for c in attrs["camera_names"]}
    arrays = {name: _read(path, f, name, ()) for name in ARRAYS}
    try:
        return Episode(images=images, **attrs, **arrays)
    except ValueError as err:
        raise CorruptDataset(f"episode file {path}: {err}") from err


def _check_schema(path: Path, f: h5py.File) -> dict:
    """The file's attributes, fields and shapes (no data is read); returns its layout (`_layout`)."""
    try:
        for name in ATTRIBUTES:
            if name not in f.attrs:
                raise CorruptDataset(f"episode file {path}: missing attribute {name!r}")
        version = int(f.attrs["schema_version"])
        if version != SCHEMA_VERSION:
            raise CorruptDataset(f"episode file {path}: schema version {version}, this code reads {SCHEMA_VERSION}")
        cameras = _attributes(path, f)["camera_names"]
        fields = list(ARRAYS) + [f"images/{c}" for c in cameras]
        for name in fields:
            if name not in f:
                raise CorruptDataset(f"episode file {path}: missing field {name!r}")
    except CorruptDataset:
        raise
    except (*_READ_ERRORS, TypeError) as err:
        raise CorruptDataset(f"corrupt episode file {path}: {_why(err)}") from err
    shapes = {}
    for name in fields:
        try:
            shapes[name] = tuple(f[name].shape)
        except _READ_ERRORS as err:
            raise CorruptDataset(f"corrupt episode file {path}: cannot open field {name!r}: {_why(err)}") from err
    steps = {name: shape[0] if shape else None for name, shape in shapes.items()}
    if len(set(steps.values())) != 1:
        raise CorruptDataset(f"episode file {path}: fields disagree on the number of steps: {steps}")
    S, C = steps["actions"], len(cameras)
    N = shapes["chains"][2] if len(shapes["chains"]) == 4 else None
    expected = {
        "joint_positions": "(S, J)",
        "actions": "(S, A)",
        "intrinsics": (S, C, 3, 3),
        "world_to_camera": (S, C, 4, 4),
        "chains": (S, C, N, 2),
        "chain_visible": (S, C, N),
    }
    for name, shape in expected.items():
        ok = len(shapes[name]) == 2 if isinstance(shape, str) else shapes[name] == shape
        if not ok:
            raise CorruptDataset(f"episode file {path}: field {name!r} has shape {shapes[name]}, expected {shape}")
    for camera in cameras:
        shape = shapes[f"images/{camera}"]
        if len(shape) != 4 or shape[-1] != 3:
            expected = "(S, H, W, 3)"
            raise CorruptDataset(f"episode file {path}: field 'images/{camera}' has shape {shape}, expected {expected}")
    return _layout(cameras, shapes)


def _layout(cameras: tuple[str, ...], shapes: dict) -> dict:
    """What every episode of one folder shares: the samples, the model and the head are built for it."""
    sizes = [f"{shapes[f'images/{c}'][2]}x{shapes[f'images/{c}'][1]}" for c in cameras]
    return {
        "cameras": tuple(cameras),
        "image size (W x H)": sizes[0] if len(set(sizes)) == 1 else ", ".join(sizes) if sizes else None,
        "chain points": shapes["chains"][2],
        "action size": shapes["actions"][1],
    }


def _same_layout(path: Path, layout: dict, reference: Path, expected: dict) -> None:
    for name, value in layout.items():
        if name == "action size" and 0 in (value, expected[name]):
            continue  # a video without actions (S, 0) sits beside annotated ones (importers.keypoints)
        if value != expected[name]:
            raise InconsistentDataset(
                f"episode {path}: {name} {value!r} differs from the {expected[name]!r} of the episodes already in "
                f"{path.parent} ({reference.name}); one folder holds one layout: record the changed settings into "
                f"another folder, or delete {path.parent} to record it again"
            )


def check_episode_file(path: str | Path) -> None:
    """Read the episode file at `path` whole (every field, every frame, their checksums) and validate it as an
    `Episode` (shapes, finite numbers); raise a CorruptDataset naming the file and what is wrong."""
    path = Path(path)
    with _open(path) as f:
        _check_schema(path, f)
        _episode(path, f)


def _folder_layout(root: Path, skip: Path) -> tuple[Path, dict] | None:
    """The layout of the first readable episode of `root` other than `skip` (None: there is none)."""
    for path in sorted(p for p in root.iterdir() if _EPISODE.fullmatch(p.name) and p != skip):
        try:
            with _open(path) as f:
                return path, _check_schema(path, f)
        except CorruptDataset:
            continue  # a damaged episode says nothing about the folder (prepare records it again)
    return None


def write_episode(root: str | Path, index: int, episode: Episode, compression: int = 4) -> Path:
    """Write `episode` as `root/episode_<index>.h5`, atomically (built in memory, then written whole)."""
    root = Path(root)
    root.mkdir(parents=True, exist_ok=True)
    path = root / f"episode_{index:06d}.h5"
    folder = _folder_layout(root, path)
    if folder is not None:
        shapes = {f"images/{c}": episode.images[c].shape for c in episode.camera_names}
        shapes |= {name: np.shape(getattr(episode, name)) for name in ("chains", "actions")}
        _same_layout(path, _layout(episode.camera_names, shapes), *folder)
    buffer = io.BytesIO()  # HDF5 never writes to the disk itself: it cannot close a file whose writes failed
    with h5py.File(buffer, "w") as f:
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
                fletcher32=True,
            )
        for name in ARRAYS:
            data = np.asarray(getattr(episode, name))
            chunked = data.size > 0  # an empty array cannot be chunked, and so carries no checksum
            f.create_dataset(name, data=data, chunks=data.shape if chunked else None, fletcher32=chunked)
    return atomic_bytes(path, buffer.getbuffer())


def finished_episodes(root: str | Path, verify: bool = False) -> int:
    """How many consecutive episodes (from index 0) a dataset folder already holds: where `prepare` resumes.
    With `verify`, an episode counts only when it reads whole (`EpisodeStore.is_intact`), so a resume records a
    damaged episode, and those after it, again (each is written over atomically)."""
    root = Path(root)
    if not root.is_dir():
        return 0
    present = {int(m.group(1)) for p in root.iterdir() if (m := _EPISODE.fullmatch(p.name))}
    count = 0
    while count in present and (not verify or EpisodeStore.is_intact(root / f"episode_{count:06d}.h5")):
        count += 1
    return count
