"""LeRobotDataset v3.0 (Hugging Face LeRobot): parquet frames, mp4 videos holding several episodes each.

Source layout:
    meta/info.json                          codebase_version "v3.0", fps, features {name: {dtype, shape, ...}},
                                            data_path and video_path templates (chunk_index, file_index, video_key)
    meta/episodes/chunk-000/file-000.parquet  one row per episode: episode_index, tasks (list of strings), length,
                                            data/chunk_index, data/file_index, videos/<key>/chunk_index,
                                            videos/<key>/file_index, videos/<key>/from_timestamp, ...
    meta/tasks.parquet                      task_index and the task string (pandas' index column)
    data/chunk-XXX/file-YYY.parquet         one row per frame of several episodes: observation.state, action,
                                            timestamp, frame_index, episode_index, index, task_index
    videos/<key>/chunk-XXX/file-YYY.mp4     the frames of several episodes, one after another
A frame's picture is the mp4 frame at time from_timestamp + timestamp, i.e. frame round((from + t) * fps); the
mp4s are read forward with imageio-ffmpeg's ffmpeg (h264, hevc or LeRobot's default AV1). A dataset recorded
without videos (`use_videos=False`) has image features (dtype "image") instead: each frame's picture is in its
row of the data file, and meta/episodes has no videos/ columns (lerobot_frames.py reads both kinds).

LeRobot stores no camera parameters, so the caller supplies the geometry, one of two ways:
  * a robot: `robot` (a vkt_chain name), the joints from observation.state (`joint_map` {joint: state
    dimension} plus `fixed_joints` {joint: value}, or `state_to_joints(state (S, D))` returning {joint: (S,)} or
    (S, J) -- e.g. aloha_act.act_to_aloha_joints for LeRobot's ALOHA sim datasets), and `cameras`
    {video_key: vkt_chain Camera in the robot's base frame};
  * keypoints: `keypoints=LeRobotKeypoints(edges, columns={video_key: data column})`, where each named column
    holds K x 3 numbers per frame (u, v, visible for each keypoint, pixels of that video, vkt_chain's
    convention, as in keypoints.py); the chain comes from KeypointChain, with no robot and identity cameras.
A params file writes these as plain values, which `import_dataset` converts (`lerobot_cameras`,
`lerobot_keypoints`, `state_conversion`): a camera as {intrinsics, world_to_camera, width, height}, keypoints as
{edges, columns}, state_to_joints by name ("aloha_act").
View names drop the `observation.images.` prefix. The instruction is the task of the episode's first frame; when
its frames carry several task_index values, each run becomes a Segment.
"""

from __future__ import annotations

import itertools
import json
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from vkt_chain import Camera, load_robot_spec
from vkt_data.episode import Episode, Segment
from vkt_data.importers.aloha_act import act_to_aloha_joints
from vkt_data.importers.common import (
    SourceFormatError,
    field,
    joint_matrix,
    render_episode_chain,
    require_file,
    write_episodes,
)
from vkt_data.importers.keypoints import keypoint_chain_arrays
from vkt_data.importers.lerobot_frames import PICTURE_TYPES, Videos, parquet_images

IMAGE_PREFIX = "observation.images."
STATE_CONVERSIONS = {"aloha_act": act_to_aloha_joints}  # state_to_joints by name, as a params file gives it


@dataclass(frozen=True)
class LeRobotKeypoints:
    edges: tuple[tuple[int, int], ...]
    columns: Mapping[str, str]  # video key -> data column of K * 3 floats (u, v, visible) per frame


# --- the options as a params file gives them (plain YAML values) -----------------------------------------------
def lerobot_cameras(cameras: Mapping) -> dict[str, Camera]:
    """cameras=: {video key: a Camera, or its fields intrinsics (3x3), world_to_camera (4x4, from the robot's base
    frame), width, height}."""
    if not isinstance(cameras, Mapping) or not cameras:
        raise ValueError(f"expected a mapping video key -> camera, got {cameras!r}")
    found = {}
    for key, camera in cameras.items():
        if not isinstance(camera, Camera | Mapping):
            raise ValueError(f"{key}: expected intrinsics, world_to_camera, width and height, got {camera!r}")
        try:
            found[key] = camera if isinstance(camera, Camera) else Camera(**{"name": _view(key), **camera})
        except TypeError as err:
            raise ValueError(f"{key}: {err} (a camera has intrinsics, world_to_camera, width, height)") from err
    return found


def lerobot_keypoints(keypoints: LeRobotKeypoints | Mapping) -> LeRobotKeypoints:
    """keypoints=: a LeRobotKeypoints, or {edges: [[a, b], ...], columns: {video key: data column}}."""
    if isinstance(keypoints, LeRobotKeypoints):
        return keypoints
    expected = "{edges: [[a, b], ...], columns: {video key: data column}}"
    if not isinstance(keypoints, Mapping) or set(keypoints) != {"edges", "columns"}:
        raise ValueError(f"expected {expected}, got {keypoints!r}")
    edges, columns = keypoints["edges"], keypoints["columns"]
    pairs = isinstance(edges, Sequence) and all(isinstance(e, Sequence) and len(e) == 2 for e in edges)
    if not pairs or not edges or not isinstance(columns, Mapping) or not columns:
        raise ValueError(f"expected {expected}, got {dict(keypoints)!r}")
    return LeRobotKeypoints(tuple((int(a), int(b)) for a, b in edges), dict(columns))


def state_conversion(convert: Callable | str) -> Callable:
    """state_to_joints=: a function, or the name of one of STATE_CONVERSIONS."""
    if callable(convert):
        return convert
    if convert not in STATE_CONVERSIONS:
        raise ValueError(f"expected a function or one of {sorted(STATE_CONVERSIONS)}, got {convert!r}")
    return STATE_CONVERSIONS[convert]


def _view(key: str) -> str:
    return key.removeprefix(IMAGE_PREFIX)


def import_lerobot(
    source: str | Path,
    out_dir: str | Path,
    n_points: int = 100,
    robot: str | None = None,
    cameras: Mapping[str, Camera] | None = None,
    joint_map: Mapping[str, int] | None = None,
    fixed_joints: Mapping[str, float] | None = None,
    state_to_joints: Callable[[np.ndarray], Any] | None = None,
    keypoints: LeRobotKeypoints | None = None,
    state_key: str = "observation.state",
    action_key: str = "action",
    env: str | None = None,
) -> int:
    """Import a LeRobotDataset v3.0 folder; returns the number of episodes written (resumes)."""
    root = Path(source)
    if (cameras is None) == (keypoints is None):
        raise ValueError(
            "import_lerobot needs exactly one of cameras= (a vkt_chain Camera per video key, with robot= and "
            "joint_map= or state_to_joints=) and keypoints= (LeRobotKeypoints): LeRobot datasets carry no "
            "camera parameters"
        )
    if cameras is not None and (robot is None or (joint_map is None and state_to_joints is None)):
        raise ValueError("import_lerobot with cameras= also needs robot= and joint_map= (or state_to_joints=)")
    info, info_path = read_info(root)
    fps, features = float(field(info, "fps", info_path)), field(info, "features", info_path)
    video_keys = list(cameras if cameras is not None else keypoints.columns)
    kinds = {key: field(features, key, f"{info_path} features").get("dtype") for key in video_keys}
    for key, kind in kinds.items():
        if kind not in PICTURE_TYPES:
            raise SourceFormatError(f"{info_path}: feature {key!r} has dtype {kind!r}; expected 'video' or 'image'")
    episodes = read_episodes(root)
    tasks = read_tasks(root)
    spec = load_robot_spec(robot) if cameras is not None else None
    data, videos = _ParquetFiles(root, info, info_path), Videos(root, info.get("video_path"), info_path)
    ids = [f"episode_{int(e['episode_index']):06d}" for e in episodes]
    views = tuple(_view(key) for key in video_keys)

    def load(i: int) -> Episode:
        meta = episodes[i]
        rows, path = data.episode(meta)
        steps = len(rows["timestamp"])
        images = {}
        for key, view in zip(video_keys, views, strict=True):
            if kinds[key] == "image":  # recorded without videos: each frame's picture is in its row
                images[view] = parquet_images(field(rows, key, path), path, key)
                continue
            start = float(field(meta, f"videos/{key}/from_timestamp", "meta/episodes"))
            frames = np.rint((start + rows["timestamp"]) * fps).astype(np.int64)
            images[view] = videos.frames(key, meta, frames)
        height, width = images[views[0]].shape[1:3]
        if len({im.shape[1:3] for im in images.values()}) > 1:
            raise SourceFormatError(f"{root}: episode {ids[i]}'s videos differ in size")
        if cameras is not None:
            state = _matrix(rows, state_key, path)
            q = joint_matrix(spec.load_model(), _joints(state, joint_map, fixed_joints, state_to_joints, spec))
            for key, camera in cameras.items():
                if (camera.width, camera.height) != (width, height):
                    raise ValueError(
                        f"camera for {key!r} is {camera.width}x{camera.height}; its video is {width}x{height}"
                    )
            arrays = render_episode_chain(spec.chain(), q, [list(cameras.values())] * steps, n_points)
        else:
            q = np.zeros((steps, 0))
            marks = np.stack([_matrix(rows, keypoints.columns[k], path).reshape(steps, -1, 3) for k in video_keys], 1)
            arrays = keypoint_chain_arrays(
                keypoints.edges, marks[..., :2], marks[..., 2] > 0.5, width, height, n_points
            )
        task_index = rows.get("task_index")
        instruction = _first_task(meta, task_index, tasks)
        return Episode(
            env=env or f"lerobot/{root.name}",
            robot=spec.name if spec else "",
            task=instruction,
            instruction=instruction,
            camera_names=views,
            images=images,
            joint_positions=q,
            actions=_matrix(rows, action_key, path).astype(np.float32),
            segments=_segments(task_index, tasks),
            metadata={"source": ids[i], "fps": fps},
            **vars(arrays),
        )

    return write_episodes(out_dir, ids, load, f"lerobot {root.name}")


# --- metadata ---------------------------------------------------------------------------------------------------
def read_info(root: Path) -> tuple[dict, Path]:
    path = require_file(root / "meta" / "info.json", "LeRobot info.json")
    info = json.loads(path.read_text())
    version = str(info.get("codebase_version", ""))
    if not version.startswith("v3"):
        raise SourceFormatError(f"{path}: codebase_version is {version!r}; this importer reads LeRobotDataset v3.0")
    return info, path


def read_episodes(root: Path) -> list[dict]:
    """Rows of meta/episodes/**.parquet (stats columns left out), by episode_index."""
    import pyarrow.parquet as pq

    files = sorted((root / "meta" / "episodes").rglob("*.parquet"))
    if not files:
        raise FileNotFoundError(f"no episode metadata: {root / 'meta' / 'episodes'} holds no parquet file")
    rows = []
    for path in files:
        names = [n for n in pq.read_schema(path).names if not n.startswith("stats/")]
        for name in ("episode_index", "length", "data/chunk_index", "data/file_index"):
            if name not in names:
                raise SourceFormatError(f"{path}: missing column {name!r}")
        rows += pq.read_table(path, columns=names).to_pylist()
    return sorted(rows, key=lambda r: int(r["episode_index"]))


def read_tasks(root: Path) -> dict[int, str]:
    """task_index -> task string (pandas writes the task strings as the table's index column)."""
    import pyarrow.parquet as pq

    path = root / "meta" / "tasks.parquet"
    if not path.is_file():
        return {}
    table = pq.read_table(path).to_pydict()
    text = next((table[k] for k in ("task", "__index_level_0__") if k in table), None)
    if "task_index" not in table or text is None:
        raise SourceFormatError(f"{path}: expected columns 'task_index' and 'task' (or a pandas index of tasks)")
    return {int(i): str(t) for i, t in zip(table["task_index"], text, strict=True)}


def _first_task(meta: dict, task_index: np.ndarray | None, tasks: dict[int, str]) -> str:
    """The task of the episode's first frame; else the first of meta/episodes' `tasks` (LeRobot lists them from
    a set, in no particular order)."""
    if task_index is not None and int(task_index[0]) in tasks:
        return tasks[int(task_index[0])]
    listed = meta.get("tasks")
    return str(listed[0]) if listed else ""


def _segments(task_index: np.ndarray | None, tasks: dict[int, str]) -> tuple[Segment, ...]:
    if task_index is None or len(np.unique(task_index)) < 2:
        return ()
    cuts = [0, *(np.flatnonzero(np.diff(task_index)) + 1).tolist(), len(task_index)]
    return tuple(
        Segment(a, b, tasks.get(int(task_index[a]), ""), tasks.get(int(task_index[a]), ""))
        for a, b in itertools.pairwise(cuts)
    )


def _joints(state, joint_map, fixed_joints, state_to_joints, spec) -> dict[str, np.ndarray]:
    if state_to_joints is not None:
        joints = state_to_joints(state)
        if isinstance(joints, Mapping):
            return dict(joints)
        joints = np.asarray(joints, dtype=np.float64)
        names = spec.load_model().joint_names
        if joints.shape != (len(state), len(names)):
            raise ValueError(f"state_to_joints returned shape {joints.shape}; expected {(len(state), len(names))}")
        return dict(zip(names, joints.T, strict=True))
    for joint, dim in joint_map.items():
        if not 0 <= int(dim) < state.shape[1]:
            raise ValueError(f"joint_map[{joint!r}] = {dim} is outside the state's {state.shape[1]} dimensions")
    columns = {joint: state[:, int(dim)] for joint, dim in joint_map.items()}
    return columns | {joint: np.full(len(state), float(v)) for joint, v in (fixed_joints or {}).items()}


# --- rows -------------------------------------------------------------------------------------------------------
def _matrix(rows: dict[str, np.ndarray], key: str, path: Path) -> np.ndarray:
    values = field(rows, key, path)
    return values.reshape(len(values), -1)


class _ParquetFiles:
    """The rows of one episode from its data file; the last file read stays cached (episodes share files)."""

    def __init__(self, root: Path, info: dict, info_path: Path):
        self.root, self.template = root, str(field(info, "data_path", info_path))
        self._path: Path | None = None
        self._table = None

    def episode(self, meta: dict) -> tuple[dict[str, np.ndarray], Path]:
        import pyarrow.compute as pc
        import pyarrow.parquet as pq

        chunk, file = int(meta["data/chunk_index"]), int(meta["data/file_index"])
        path = self.root / self.template.format(chunk_index=chunk, file_index=file)
        if path != self._path:
            self._table, self._path = pq.read_table(require_file(path, "LeRobot data file")), path
        for name in ("episode_index", "frame_index", "timestamp"):
            if name not in self._table.column_names:
                raise SourceFormatError(f"{path}: missing column {name!r}")
        table = self._table.filter(pc.equal(self._table["episode_index"], int(meta["episode_index"])))
        table = table.sort_by("frame_index")
        rows = {name: _numpy(table[name]) for name in table.column_names}
        if len(table) != int(meta["length"]) or not np.array_equal(rows["frame_index"], np.arange(len(table))):
            raise SourceFormatError(
                f"{path}: episode {meta['episode_index']} has {len(table)} rows with frame_index "
                f"{rows['frame_index'][:5].tolist()}...; meta/episodes says length {meta['length']} from frame 0"
            )
        return rows, path


def _numpy(column) -> np.ndarray:
    import pyarrow as pa

    column = column.combine_chunks()
    if pa.types.is_list(column.type) or pa.types.is_fixed_size_list(column.type) or pa.types.is_large_list(column.type):
        flat = column.flatten().to_numpy(zero_copy_only=False)
        return flat.reshape(len(column), -1) if len(column) else flat.reshape(0, 0)
    return column.to_numpy(zero_copy_only=False)
