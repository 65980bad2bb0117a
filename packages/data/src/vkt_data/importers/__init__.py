"""Importers: the real benchmarks' data formats -> the episode store, the same episodes the recorders write.

    from vkt_data.importers import import_dataset
    import_dataset("calvin", "task_D_D/training", "data/calvin", n_points=100)
    import_dataset("aloha_act", "sim_transfer_cube_scripted", "data/aloha", cameras=("top",))

Each format has one module and one function `import_<format>(source, out_dir, n_points=100, **options) -> int`
(episodes written). Every importer lists its source episodes in a fixed order, writes each as one store episode
atomically, and resumes: a second call writes only the episodes not yet in `out_dir`. Chains are rendered by
vkt_chain from the robot model and the cameras (Calvin, RLBench, ALOHA ACT, LeRobot with a robot), or built from
2D keypoints (the keypoint format, LeRobot with keypoints). Camera extrinsics are stored in the robot model's
root frame, where forward kinematics lives.

    calvin     Calvin split folders: episode_XXXXXXX.npz + lang_annotations/auto_lang_ann.npy   (calvin.py)
    rlbench    RLBench episode folders: low_dim_obs.pkl + <cam>_rgb/<i>.png                      (rlbench.py)
    aloha_act  ACT's episode_<n>.hdf5 (sim ALOHA, gym_aloha's MJCF cameras)                      (aloha_act.py)
    lerobot    LeRobotDataset v3.0: parquet + mp4; the caller gives cameras or keypoints        (lerobot.py)
    keypoints  our annotation.json per video: 2D keypoints and edges, no robot model            (keypoints.py)
"""

from __future__ import annotations

import difflib
from collections.abc import Callable
from pathlib import Path

from vkt_data.importers.aloha_act import import_aloha_act
from vkt_data.importers.calvin import CalvinConfig, CalvinStaticCamera, import_calvin
from vkt_data.importers.common import SourceFormatError
from vkt_data.importers.keypoints import import_keypoints, write_annotation
from vkt_data.importers.lerobot import LeRobotKeypoints, import_lerobot
from vkt_data.importers.rlbench import RLBenchConfig, import_rlbench

IMPORTERS: dict[str, Callable[..., int]] = {
    "calvin": import_calvin,
    "rlbench": import_rlbench,
    "aloha_act": import_aloha_act,
    "lerobot": import_lerobot,
    "keypoints": import_keypoints,
}


def import_dataset(format: str, source: str | Path, out_dir: str | Path, **options) -> int:
    """Import `source` in `format` (a key of IMPORTERS) into the store folder `out_dir`; returns episodes written.
    Episodes already in `out_dir` are kept and skipped (resuming)."""
    if format not in IMPORTERS:
        close = difflib.get_close_matches(format, list(IMPORTERS), n=2)
        hint = f"; did you mean {', '.join(map(repr, close))}?" if close else ""
        raise ValueError(f"unknown dataset format {format!r}{hint} (known: {', '.join(IMPORTERS)})")
    return IMPORTERS[format](source, out_dir, **options)


__all__ = [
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
    "write_annotation",
]
