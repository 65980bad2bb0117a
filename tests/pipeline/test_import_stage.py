"""Real datasets through the pipeline: `vkt import FORMAT SOURCE NAME` and the import stage (`vkt import-dataset
NAME`, params imports) write data/imported/NAME from a LeRobotDataset v3.0 and from keypoint annotations, with the
options as params and the command line write them; malformed input is refused in one line naming the file and
field; a killed import resumes; a pretrain run mixes an import like an environment, and no policy may use one. The
slow test runs `dvc repro` in a copy of the repository: with no import the data/imported dependency exists, and a
pretrain run on an imported LeRobot dataset trains. (The importers themselves, chains included: tests/data.)"""

from __future__ import annotations

import copy
import json
import logging
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import yaml

from helpers.lerobot_v3 import KEY, plain_options, write_lerobot_dataset
from helpers.workspace import run, smoke, workspace
from vkt_data.importers import write_annotation
from vkt_data.store import EpisodeStore
from vkt_pipeline.cli import main
from vkt_pipeline.params import Params, ParamsError
from vkt_pipeline.stages import imports as stage

NAME = "panda"
STORE = Path("data/imported") / NAME


def with_import(raw: dict, source: Path, **changes) -> dict:
    """`raw` with the LeRobot dataset at `source` as imports.panda and a run on it alone, vkt_panda."""
    raw = copy.deepcopy(raw)
    raw["imports"] = {NAME: {"format": "lerobot", "source": str(source), **plain_options(), **changes}}
    raw["pretrain"]["runs"]["vkt_panda"] = {"variant": "vkt", "envs": [NAME]}
    return raw


@pytest.fixture(scope="module")
def lerobot(tmp_path_factory) -> Path:
    root = tmp_path_factory.mktemp("source") / "panda_reach"
    write_lerobot_dataset(root)
    return root


@pytest.fixture
def repo(tmp_path, monkeypatch, lerobot) -> Path:
    """A working folder with the smoke profile and imports.panda as params.yaml."""
    monkeypatch.chdir(tmp_path)
    (tmp_path / "params.yaml").write_text(yaml.safe_dump(with_import(smoke(), lerobot)))
    return tmp_path


def episodes(folder: Path) -> dict[str, tuple[int, int]]:
    """Each episode file's inode and modification time: the same when it was kept, not written again."""
    return {p.name: (p.stat().st_ino, p.stat().st_mtime_ns) for p in sorted(folder.glob("episode_*.h5"))}


def test_vkt_import_and_the_import_stage_write_the_same_store(repo, lerobot, caplog):
    """`vkt import` with --option values in YAML, then `vkt import-dataset` of the params entry with those options:
    the same settings, so the stage keeps the episodes and writes none."""
    options = [f"--option={key}={json.dumps(value)}" for key, value in plain_options().items()]
    main(["import", "lerobot", str(lerobot), NAME, *options])
    store = EpisodeStore(STORE)
    assert len(store) == 2 and store.episode(1).robot == "panda" and store.episode(1).camera_names == ("front",)
    record = json.loads((STORE / "import.json").read_text())
    assert record["finished"] is True and record["settings"]["n_points"] == 16  # the smoke profile's samples
    before = episodes(STORE)
    with caplog.at_level(logging.INFO):
        main(["import-dataset", NAME])
    assert "import panda: 2 episodes in data/imported/panda (2 were already there)" in caplog.text
    assert episodes(STORE) == before and json.loads((STORE / "import.json").read_text()) == record


def test_keypoint_annotations_and_lerobot_keypoints_import_with_plain_options(repo, lerobot):
    """The keypoint format (annotation.json per video), and LeRobot's keypoint column given as {edges, columns}."""
    rng = np.random.default_rng(0)
    images = rng.integers(0, 255, (3, 24, 32, 3), dtype=np.uint8)
    marks = rng.uniform(2, 20, (3, 3, 2))
    for video in ("a", "b"):
        write_annotation(repo / "videos" / video, dataset="bridge", instruction="wipe", keypoint_names=["x", "y", "z"],
                         edges=[[0, 1], [1, 2]], images=images, keypoints=marks, visible=np.ones((3, 3)))  # fmt: skip
    main(["import", "keypoints", "videos", "bridge", "--option", "env_prefix=ours"])
    episode = EpisodeStore("data/imported/bridge").episode(1)
    assert episode.env == "ours/bridge" and episode.chains.shape == (3, 1, 16, 2)
    keypoints = "keypoints={edges: [[0, 1], [1, 2]], columns: {observation.images.front: observation.keypoints}}"
    main(["import", "lerobot", str(lerobot), "marks", "--option", keypoints])
    assert EpisodeStore("data/imported/marks").episode(0).robot == ""


def test_malformed_input_is_refused_in_one_line_naming_file_and_field(repo, lerobot, tmp_path, caplog):
    broken = tmp_path / "broken"
    write_lerobot_dataset(broken)
    info = json.loads((broken / "meta/info.json").read_text())
    del info["fps"]
    (broken / "meta/info.json").write_text(json.dumps(info))
    options = [f"--option={key}={json.dumps(value)}" for key, value in plain_options().items()]
    done = subprocess.run(
        [sys.executable, "-m", "vkt_pipeline.cli", "import", "lerobot", str(broken), "broken", *options],
        capture_output=True, text=True, cwd=repo,
    )  # fmt: skip
    lines = [line for line in done.stderr.splitlines() if " vkt: " in line]
    assert done.returncode == 2 and "Traceback" not in done.stderr, done.stderr
    assert len(lines) == 1 and f" vkt: vkt import: {broken}/meta/info.json: missing key 'fps'; it has [" in lines[0]
    with pytest.raises(SystemExit) as exit_:  # a misspelt option: named as the params entry's key would be
        main(["import", "lerobot", str(lerobot), "x", "--option", "camras={}"])
    assert exit_.value.code == 2 and "vkt import: params imports.x.camras: no such field; did you mean 'cameras'?" in (
        caplog.text
    )


def test_an_option_of_the_wrong_form_is_named_with_the_form_expected(repo, lerobot, caplog):
    options = [f"--option={key}={json.dumps(value)}" for key, value in plain_options().items() if key != "joint_map"]
    with pytest.raises(SystemExit) as exit_:  # was: an AttributeError in lerobot.py, a list has no items()
        main(["import", "lerobot", str(lerobot), "x", *options, "--option", "joint_map=[0, 1, 2]"])
    [line] = [r.getMessage() for r in caplog.records if r.levelname == "ERROR"]
    assert exit_.value.code == 2 and line == (
        "vkt import: params imports.x.joint_map: expected a mapping of strings to integers or null, got [0, 1, 2]"
    )


def test_vkt_import_refuses_a_name_params_refuse(repo, caplog):
    """`vkt import keypoints SRC aloha` wrote data/imported/aloha, which no params could use (a run's envs entry
    `aloha` is the environment)."""
    rng = np.random.default_rng(0)
    write_annotation(repo / "videos" / "a", dataset="bridge", instruction="wipe", keypoint_names=["x", "y"],
                     edges=[[0, 1]], images=rng.integers(0, 255, (2, 24, 32, 3), dtype=np.uint8),
                     keypoints=rng.uniform(2, 20, (2, 2, 2)), visible=np.ones((2, 2)))  # fmt: skip
    with caplog.at_level(logging.ERROR, logger="vkt"), pytest.raises(SystemExit) as exit_:
        main(["import", "keypoints", "videos", "aloha"])
    assert exit_.value.code == 2
    assert "vkt import: params imports.aloha: expected a name that is no environment's, got 'aloha'" in caplog.text
    assert not Path("data/imported/aloha").exists()


def test_a_failed_import_of_a_folder_without_episodes_leaves_nothing(repo, lerobot, caplog):
    """A failed import of an empty folder left import.json (finished: false); with --fresh it had deleted the
    import before it, too."""
    main(["import", "lerobot", str(lerobot), "wipes", "--option", "keypoints={edges: [[0, 1]], columns: {"
          "observation.images.front: observation.keypoints}}"])  # fmt: skip
    before = episodes(Path("data/imported/wipes"))
    (repo / "empty").mkdir()
    with caplog.at_level(logging.ERROR, logger="vkt"), pytest.raises(SystemExit) as exit_:
        main(["import", "keypoints", "empty", "wipes", "--fresh"])
    assert exit_.value.code == 2 and "vkt import: empty: an empty folder: nothing to import" in caplog.text
    assert episodes(Path("data/imported/wipes")) == before  # checked before anything was deleted
    (repo / "empty" / "notes.txt").write_text("no annotation here")
    with pytest.raises(SystemExit) as exit_:
        main(["import", "keypoints", "empty", "notes"])
    assert exit_.value.code == 2 and "vkt import: no annotation.json below empty" in caplog.text
    assert not Path("data/imported/notes").exists()


@pytest.mark.parametrize(
    ("change", "message"),
    [
        (
            {"format": "lerobt"},
            r"imports\.panda\.format: expected one of \['calvin_dataset', 'rlbench_dataset', 'aloha_act'",
        ),
        ({"n_points": 8}, r"imports\.panda\.n_points: expected no value \(samples\.n_points sets it\)"),
        ({"robot": 3}, r"imports\.panda\.robot: expected a string or null, got 3"),
        ({"cameras": {KEY: {"intrinsics": [[1, 0, 0]]}}}, r"imports\.panda\.cameras: observation\.images\.front: "),
        ({"keypoints": {"edges": [[0, 1]]}}, r"imports\.panda\.keypoints: expected \{edges: "),
        ({"state_to_joints": "act"}, r"imports\.panda\.state_to_joints: expected a function or one of \['aloha_act'\]"),
    ],
)
def test_an_imports_entry_is_checked_at_load_naming_its_path(lerobot, change, message):
    with pytest.raises(ParamsError, match=message):
        Params.parse(with_import(smoke(), lerobot, **change))


def test_calvin_rlbench_and_aloha_options_are_checked_at_load(lerobot):
    """Each format's own options, as a params entry holds them (no source is read at load)."""

    def entry(format: str, **options) -> dict:
        raw = copy.deepcopy(smoke())
        raw["imports"] = {"real": {"format": format, "source": str(lerobot), **options}}
        return raw

    assert Params.parse(entry("calvin_dataset", config={"base_position": [0, 0, 0.1], "camera": {"fov": 12.0}}))
    message = r"imports\.real\.config\.base_positon: no such field; did you mean 'base_position'\?"
    with pytest.raises(ParamsError, match=message):
        Params.parse(entry("calvin_dataset", config={"base_positon": [0, 0, 0]}))
    with pytest.raises(ParamsError, match=r"imports\.real\.config\.camera\.fov: expected a number, got 'wide'"):
        Params.parse(entry("calvin_dataset", config={"camera": {"fov": "wide"}}))
    message = r"imports\.real\.config: expected a mapping of RLBenchDatasetConfig fields, got 'front'"
    with pytest.raises(ParamsError, match=message):
        Params.parse(entry("rlbench_dataset", config="front"))
    with pytest.raises(ParamsError, match=r"imports\.real\.cameras: expected a list of strings, got 'top'"):
        Params.parse(entry("aloha_act", cameras="top"))
    with pytest.raises(ParamsError, match=r"imports\.kuka: expected a name that is no environment's"):
        Params.parse({**entry("keypoints"), "imports": {"kuka": {"format": "keypoints", "source": "x"}}})


def test_a_run_mixes_an_import_like_an_environment_and_no_policy_uses_one(tmp_path, monkeypatch, make_episode):
    """pretrain reads data/imported/<name> with its mix weight and records its import.json settings; a policy on
    an imported dataset is refused (there is no simulator to evaluate it in)."""
    from vkt_data.store import write_episode
    from vkt_pipeline.stages import pretrain

    monkeypatch.chdir(tmp_path)
    raw = with_import(smoke(), tmp_path)
    raw["pretrain"]["runs"]["vkt_mixed"] = {"variant": "vkt", "envs": ["kuka", NAME]}
    raw["pretrain"]["mix_weights"] = {NAME: 3.0}
    params = Params.parse(raw)
    write_episode(Path("data/kuka"), 0, make_episode(env="kuka"))
    write_episode(STORE, 0, make_episode(env="real"))
    (STORE / "import.json").write_text(json.dumps({"finished": True, "settings": {"format": "lerobot"}}))
    seen = {}

    def trained(config, samples, probabilities, *args, record, **options):
        seen.update(roots=[s.store.root for s in samples], probabilities=probabilities, data=record["data"])

    monkeypatch.setattr(pretrain, "pretrain_backbone", trained)
    pretrain.pretrain(params, "vkt_mixed")
    assert seen == {
        "roots": [Path("data/kuka"), STORE],
        "probabilities": [1.0, 3.0],
        "data": {"kuka": None, NAME: {"format": "lerobot"}},
    }
    raw["policies"]["vkt_mixed-panda"] = {"backbone": "vkt_mixed", "env": NAME}
    with pytest.raises(ParamsError, match=r"policies\.vkt_mixed-panda\.env: 'panda' is an imported dataset .* no "):
        Params.parse(raw)


def test_a_killed_import_keeps_its_finished_episodes_and_resumes(repo, lerobot, monkeypatch, caplog):
    """Killed while it writes the second episode: the rerun keeps the first as it is and ends with the bytes of an
    uninterrupted import; other settings are then refused, naming what changed."""
    from vkt_data.importers import common

    params = Params.parse(yaml.safe_load(Path("params.yaml").read_text()))
    write = common.write_episode

    def killed_at_the_second(out, index, episode):
        if index == 1:
            (Path(out) / ".episode_000001.h5.tmp").write_bytes(b"half")  # what a kill mid-write leaves
            raise KeyboardInterrupt
        write(out, index, episode)

    monkeypatch.setattr(common, "write_episode", killed_at_the_second)
    with pytest.raises(KeyboardInterrupt):
        stage.import_named(params, NAME)
    assert json.loads((STORE / "import.json").read_text())["finished"] is False
    first = episodes(STORE)["episode_000000.h5"]
    monkeypatch.setattr(common, "write_episode", write)
    with caplog.at_level(logging.INFO):
        assert stage.import_named(params, NAME) == 2
    assert "import panda: resuming data/imported/panda after its 1 finished episodes" in caplog.text
    assert episodes(STORE)["episode_000000.h5"] == first and not list(STORE.glob(".*"))
    stage.import_entry(params.imports[NAME], "whole", 16)
    for name in ("episode_000000.h5", "episode_000001.h5"):
        assert (STORE / name).read_bytes() == (Path("data/imported/whole") / name).read_bytes()
    with pytest.raises(ValueError, match=r"other settings \(n_points: 16 -> 20\).*--fresh"):
        stage.import_entry(params.imports[NAME], NAME, 20)


@pytest.mark.slow
@pytest.mark.filterwarnings("ignore::DeprecationWarning:dvc.*")
def test_dvc_repro_trains_a_pretrain_run_on_an_imported_lerobot_dataset(tmp_path, lerobot):
    """A copy of the repository on the smoke profile: with no import, every pretrain stage finds its data/imported
    dependency; with imports.panda (the LeRobot dataset) and a run on it, `dvc repro` imports it and trains the run,
    which is up to date afterwards. (`-s` for the run: the simulated environments' prepare stages, upstream of
    every pretrain stage, would record their demonstrations first.)"""
    folder = workspace(tmp_path / "repo")
    changes = json.loads(run(folder, "dvc", "status", "--json"))
    pretrain = {stage: change for stage, change in changes.items() if stage.startswith("pretrain@")}
    assert pretrain and all(c[0]["changed deps"]["data/imported"] == "modified" for c in pretrain.values()), pretrain
    (folder / "params.yaml").write_text(yaml.safe_dump(with_import(smoke(), lerobot), sort_keys=False))
    for env in ("aloha", "metaworld", "calvin", "kuka", "validation"):  # every pretrain stage depends on them: -s
        (folder / "data" / env).mkdir()  # runs none (data/validation: the held-out splits, of the simulators only)
    log = run(folder, "dvc", "repro", "import@panda") + run(folder, "dvc", "repro", "-s", "pretrain@vkt_panda")
    assert "Running stage 'import@panda'" in log and "Running stage 'pretrain@vkt_panda'" in log, log[-3000:]
    metrics = json.loads((folder / "runs/pretrain/vkt_panda/metrics.json").read_text())
    assert metrics and metrics[-1]["step"] == 12 and np.isfinite(metrics[-1]["loss"])
    assert len(EpisodeStore(folder / STORE)) == 2
    status = run(folder, "dvc", "status", "pretrain@vkt_panda")
    assert "changed" not in status, status
