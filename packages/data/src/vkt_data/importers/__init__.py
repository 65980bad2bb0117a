"""Importers: the real benchmarks' data formats -> the episode store, the same episodes the recorders write.

    from vkt_data.importers import import_dataset
    import_dataset("calvin", "task_D_D/training", "data/calvin", n_points=100)
    import_dataset("aloha_act", "sim_transfer_cube_scripted", "data/aloha", cameras=("top",))

Each format has one module and one function `import_<format>(source, out_dir, n_points=100, **options) -> int`
(episodes written); `import_dataset` also takes the options as a params file writes them (`importer_arguments`).
Every importer lists its source episodes in a fixed order, writes each as one store episode atomically, and
resumes: a second call writes only the episodes not yet in `out_dir`. Chains are rendered by vkt_chain from the
robot model and the cameras (Calvin, RLBench, ALOHA ACT, LeRobot with a robot), or built from 2D keypoints (the
keypoint format, LeRobot with keypoints). Camera extrinsics are stored in the robot model's root frame, where
forward kinematics lives.

    calvin     Calvin split folders: episode_XXXXXXX.npz + lang_annotations/auto_lang_ann.npy   (calvin.py)
    rlbench    RLBench episode folders: low_dim_obs.pkl + <cam>_rgb/<i>.png                      (rlbench.py)
    aloha_act  ACT's episode_<n>.hdf5 (sim ALOHA, gym_aloha's MJCF cameras)                      (aloha_act.py)
    lerobot    LeRobotDataset v3.0: parquet + mp4 (or images in the parquet); cameras or keypoints (lerobot.py)
    keypoints  our annotation.json per video: 2D keypoints and edges, no robot model            (keypoints.py)
"""

from __future__ import annotations

import inspect
from collections.abc import Callable, Mapping
from pathlib import Path
from typing import Any

from vkt_core.names import did_you_mean
from vkt_data.importers.aloha_act import import_aloha_act
from vkt_data.importers.calvin import CalvinConfig, CalvinStaticCamera, calvin_config, import_calvin
from vkt_data.importers.common import SourceFormatError
from vkt_data.importers.keypoints import import_keypoints, write_annotation
from vkt_data.importers.lerobot import (
    LeRobotKeypoints,
    import_lerobot,
    lerobot_cameras,
    lerobot_keypoints,
    state_conversion,
)
from vkt_data.importers.rlbench import RLBenchConfig, import_rlbench, rlbench_config

IMPORTERS: dict[str, Callable[..., int]] = {
    "calvin": import_calvin,
    "rlbench": import_rlbench,
    "aloha_act": import_aloha_act,
    "lerobot": import_lerobot,
    "keypoints": import_keypoints,
}


# the options whose plain values (YAML: numbers, strings, lists, mappings) become the importer's objects
CONVERTERS: dict[tuple[str, str], Callable[[Any], Any]] = {
    ("calvin", "config"): calvin_config,
    ("rlbench", "config"): rlbench_config,
    ("lerobot", "cameras"): lerobot_cameras,
    ("lerobot", "keypoints"): lerobot_keypoints,
    ("lerobot", "state_to_joints"): state_conversion,
}


def importer(format: str) -> Callable[..., int]:
    """The import function of `format`, or an error naming the known formats."""
    if format not in IMPORTERS:
        hint = did_you_mean(format, IMPORTERS, n=2)
        raise ValueError(f"unknown dataset format {format!r}{hint} (known: {', '.join(IMPORTERS)})")
    return IMPORTERS[format]


def importer_options(format: str) -> list[str]:
    """The options of a format's importer: its keyword arguments but source and out_dir."""
    return [name for name in inspect.signature(importer(format)).parameters if name not in ("source", "out_dir")]


def importer_option(format: str, name: str, value: Any) -> Any:
    """One option's value as the importer takes it: a plain value converted (CONVERTERS), anything else as it is."""
    convert = CONVERTERS.get((format, name))
    return value if convert is None or value is None else convert(value)


def importer_arguments(format: str, options: Mapping[str, Any]) -> dict[str, Any]:
    """The importer's keyword arguments from `options`, plain values or the importer's objects; an unknown option
    is an error naming the close ones, a malformed value one naming the option."""
    known = importer_options(format)
    arguments = {}
    for name, value in options.items():
        if name not in known:
            hint = did_you_mean(name, known)
            raise ValueError(f"{format} importer: no option {name!r}{hint} (its options: {', '.join(known)})")
        try:
            arguments[name] = importer_option(format, name, value)
        except ValueError as err:
            raise ValueError(f"{format} importer option {name}: {err}") from err
    return arguments


def import_dataset(format: str, source: str | Path, out_dir: str | Path, **options) -> int:
    """Import `source` in `format` (a key of IMPORTERS) into the store folder `out_dir`; returns episodes written.
    Episodes already in `out_dir` are kept and skipped (resuming). `options` as `importer_arguments` takes them."""
    return importer(format)(source, out_dir, **importer_arguments(format, options))


__all__ = [
    "CONVERTERS",
    "IMPORTERS",
    "CalvinConfig",
    "CalvinStaticCamera",
    "LeRobotKeypoints",
    "RLBenchConfig",
    "SourceFormatError",
    "import_aloha_act",
    "import_calvin",
    "import_dataset",
    "import_keypoints",
    "import_lerobot",
    "import_rlbench",
    "importer",
    "importer_arguments",
    "importer_option",
    "importer_options",
    "write_annotation",
]
