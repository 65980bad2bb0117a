"""Every importer format, end to end on the smoke profile: its small dataset (the importer tests' own writers, in
tests/data), imported by the import stage from a params `imports` entry, then a pretrain run on that import alone
trains a couple of steps: a checkpoint and a finite loss. Keypoint videos carry no actions: a VKT run learns their
chains, and a BCT run, which learns actions, is refused before training, naming the import."""

from __future__ import annotations

import copy
import json
from collections.abc import Callable
from pathlib import Path

import numpy as np
import pytest

from helpers.lerobot_v3 import plain_options, write_lerobot_dataset
from helpers.workspace import smoke
from vkt_data.importers import IMPORTERS
from vkt_pipeline.params import Params
from vkt_pipeline.stages import imports as stage
from vkt_pipeline.stages.pretrain import pretrain
from vkt_train import latest_checkpoint

STEPS = 2
NAME = "real"


def lerobot(source: Path) -> tuple[Path, dict]:
    write_lerobot_dataset(source)
    return source, plain_options()


def calvin(source: Path) -> tuple[Path, dict]:
    from helpers.calvin_files import BASE, write_calvin_split

    write_calvin_split(source / "training")
    config = {"camera": {"tiny_renderer": True}, "base_position": BASE.tolist()}  # our renders come from TinyRenderer
    return source / "training", {"config": config}


def rlbench(source: Path) -> tuple[Path, dict]:
    from helpers.rlbench_files import write_rlbench_dataset

    write_rlbench_dataset(source)
    return source, {}


def aloha_act(source: Path) -> tuple[Path, dict]:
    from helpers.aloha_act_files import write_act_episodes

    folder = source / "sim_transfer_cube_scripted"
    folder.mkdir(parents=True)
    write_act_episodes(folder)
    return folder, {}


def keypoints(source: Path) -> tuple[Path, dict]:
    from helpers.keypoint_files import write_videos

    write_videos(source, actions=None)
    return source, {}


WRITERS: dict[str, Callable[[Path], tuple[Path, dict]]] = {
    "lerobot": lerobot,
    "calvin_dataset": calvin,
    "rlbench_dataset": rlbench,
    "aloha_act": aloha_act,
    "keypoints": keypoints,
}
SIMULATED = {"calvin_dataset", "aloha_act"}  # their writers render with PyBullet or MuJoCo


def test_every_format_has_a_case():
    assert set(WRITERS) == set(IMPORTERS)


def imported(tmp_path: Path, format: str, variant: str) -> Params:
    """Params of the smoke profile with the dataset of `format` as imports.real and the run `<variant>_real` on it
    alone, for STEPS steps; the import stage has written data/imported/real (in `tmp_path`, the working folder)."""
    source, options = WRITERS[format](tmp_path / "source")
    raw = copy.deepcopy(smoke())
    raw["imports"] = {NAME: {"format": format, "source": str(source), **options}}
    raw["pretrain"]["runs"][f"{variant}_{NAME}"] = {"variant": variant, "envs": [NAME], "steps": STEPS}
    params = Params.parse(raw)
    assert stage.import_named(params, NAME) == 2
    return params


@pytest.mark.parametrize(
    ("format", "variant"),
    [
        pytest.param(format, variant, marks=[pytest.mark.sim] if format in SIMULATED else [])
        for format in WRITERS
        for variant in (("vkt",) if format == "keypoints" else ("vkt", "bct"))
    ],
)
def test_an_imported_dataset_trains_a_pretrain_run(tmp_path, monkeypatch, format, variant):
    monkeypatch.chdir(tmp_path)
    params = imported(tmp_path, format, variant)
    pretrain(params, f"{variant}_{NAME}")
    run = Path("runs/pretrain") / f"{variant}_{NAME}"
    assert latest_checkpoint(run).name == f"step_{STEPS:06d}"
    metrics = json.loads((run / "metrics.json").read_text())
    assert metrics[-1]["step"] == STEPS and np.isfinite(metrics[-1]["loss"]), metrics


def test_bct_on_an_import_without_actions_is_refused_naming_it(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    params = imported(tmp_path, "keypoints", "bct")
    refused = r"pretrain run 'bct_real': variant bct learns actions, but imports\.real \(data/imported/real\) has "
    with pytest.raises(ValueError, match=refused + "2 of 2 episodes with no actions"):
        pretrain(params, "bct_real")
    assert not Path("runs/pretrain/bct_real").exists()
