"""Importers: the real benchmarks' data formats -> the episode store, the same episodes the recorders write.

    from vkt_data.importers import import_dataset
    import_dataset("calvin_dataset", "task_D_D/training", "data/calvin", n_points=100)
    import_dataset("aloha_act", "sim_transfer_cube_scripted", "data/aloha", cameras=("top",))

Each format has one module and one function `import_<format>(source, out_dir, n_points=100, **options) -> int`
(episodes written); `import_dataset` also takes the options as a params file writes them (`importer_arguments`).
Every importer lists its source episodes in a fixed order, writes each as one store episode atomically, and
resumes: a second call writes only the episodes not yet in `out_dir`. Chains are rendered by vkt_chain from the
robot model and the cameras (Calvin, RLBench, ALOHA ACT, LeRobot with a robot), or built from 2D keypoints (the
keypoint format, LeRobot with keypoints). Camera extrinsics are stored in the robot model's root frame, where
forward kinematics lives.

    calvin_dataset   CALVIN's split folders: episode_XXXXXXX.npz + lang_annotations/auto_lang_ann.npy
    rlbench_dataset  RLBench's saved demonstrations: episode folders of low_dim_obs.pkl + <cam>_rgb/<i>.png
    aloha_act        ACT's episode_<n>.hdf5 (sim ALOHA, gym_aloha's MJCF cameras)
    lerobot          LeRobotDataset v3.0: parquet + mp4 (or images in the parquet); cameras or keypoints
    keypoints        our annotation.json per video: 2D keypoints and edges, no robot model

A format is named by the tool whose files it reads, never by an environment: `calvin` and `metaworld` are the
stand-in environments (vkt_envs), `calvin_dataset` CALVIN's released data.
"""

from __future__ import annotations

import inspect
from collections.abc import Callable, Mapping
from pathlib import Path
from typing import Any

from vkt_core.configs import ConfigError
from vkt_core.names import did_you_mean
from vkt_data.importers.aloha_act import import_aloha_act
from vkt_data.importers.calvin_dataset import (
    CalvinDatasetConfig,
    CalvinStaticCamera,
    calvin_dataset_config,
    import_calvin_dataset,
)
from vkt_data.importers.common import SourceFormatError
from vkt_data.importers.keypoints import import_keypoints, write_annotation
from vkt_data.importers.lerobot import (
    LeRobotKeypoints,
    import_lerobot,
    lerobot_cameras,
    lerobot_keypoints,
    state_conversion,
)
from vkt_data.importers.rlbench_dataset import RLBenchDatasetConfig, import_rlbench_dataset, rlbench_dataset_config

IMPORTERS: dict[str, Callable[..., int]] = {
    "calvin_dataset": import_calvin_dataset,
    "rlbench_dataset": import_rlbench_dataset,
    "aloha_act": import_aloha_act,
    "lerobot": import_lerobot,
    "keypoints": import_keypoints,
}


# the options whose plain values (YAML: numbers, strings, lists, mappings) become the importer's objects
CONVERTERS: dict[tuple[str, str], Callable[[Any], Any]] = {
    ("calvin_dataset", "config"): calvin_dataset_config,
    ("rlbench_dataset", "config"): rlbench_dataset_config,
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
        except ConfigError as err:  # it names the option's own field: config.base_positon
            raise ValueError(f"{format} importer option {err}") from err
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
    "CalvinDatasetConfig",
    "CalvinStaticCamera",
    "LeRobotKeypoints",
    "RLBenchDatasetConfig",
    "SourceFormatError",
    "import_aloha_act",
    "import_calvin_dataset",
    "import_dataset",
    "import_keypoints",
    "import_lerobot",
    "import_rlbench_dataset",
    "importer",
    "importer_arguments",
    "importer_option",
    "importer_options",
    "write_annotation",
]
