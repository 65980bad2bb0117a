"""Kill and resume the way users run the pipeline: `dvc repro` (what `make repro` runs) killed mid-stage, then run
again. The stages' outputs are persistent (dvc.yaml), so DVC keeps what a killed stage finished; the stage resumes
from it when its settings are the same (and ends with the bytes of an uninterrupted run) and starts again when they
changed, saying so. A killed `dvc repro` leaves no `vkt` command running.

Each DVC test works in its own temporary copy of the repository (as tests/e2e does) on the smoke profile, with
the copied packages first on PYTHONPATH, so the code under test is the copy's. The others run in process: the
evaluate stage with its protocol replaced by a stand-in that counts its runs, prepare's settings record, and
vkt_heads.fit_head's refused and fresh resumes.
"""

from __future__ import annotations

import contextlib
import json
import logging
import shutil
import signal
import subprocess
import time
from pathlib import Path

import psutil
import pytest
import yaml

from helpers.workspace import environment, run, smoke, workspace
from vkt_core.evaluation import EvaluationRecord

KUKA = "data/kuka"
BCT = "runs/pretrain/bct_specialized_kuka"
PREPARE, PRETRAIN = "prepare@kuka", "pretrain@bct_specialized_kuka"


STARTED: list[subprocess.Popen] = []  # what `start` began, ended by `end_what_was_started` if a test fails


def start(folder: Path, *command: str) -> subprocess.Popen:
    """A command in the copy, in the background; its output goes to <copy>.log beside the copy."""
    with (folder.parent / f"{folder.name}.log").open("w") as log:
        process = subprocess.Popen(command, cwd=folder, env=environment(folder), stdout=log, stderr=subprocess.STDOUT)
    STARTED.append(process)
    return process


@pytest.fixture(autouse=True)
def end_what_was_started():
    yield
    while STARTED:
        process = STARTED.pop()
        if process.poll() is None:
            try:
                below = psutil.Process(process.pid).children(recursive=True)
            except psutil.Error:
                below = []
            for each in [*below, process]:
                with contextlib.suppress(psutil.Error, ProcessLookupError):
                    each.kill()
            process.wait()


def wait_for(condition, what: str, timeout: float = 120.0, process: subprocess.Popen | None = None) -> None:
    deadline = time.monotonic() + timeout
    while not condition():
        if process is not None and process.poll() is not None:
            pytest.fail(f"the command ended (exit {process.returncode}) before {what}")
        if time.monotonic() > deadline:
            pytest.fail(f"timed out waiting for {what}")
        time.sleep(0.05)


def vkt_children(process: subprocess.Popen) -> list[psutil.Process]:
    """The `vkt` processes below `process` (DVC runs the stage's command, `exec vkt ...`, through $SHELL -c)."""
    found = []
    for child in psutil.Process(process.pid).children(recursive=True):
        try:
            if any(Path(part).name == "vkt" for part in child.cmdline()[:2]):
                found.append(child)
        except psutil.Error:  # ended meanwhile
            continue
    return found


def ended(process: psutil.Process) -> bool:
    """Gone, or a zombie: a killed DVC's child goes to PID 1, and in a container that may never reap it."""
    try:
        return process.status() == psutil.STATUS_ZOMBIE
    except psutil.NoSuchProcess:
        return True


def kill_dvc(process: subprocess.Popen, how: signal.Signals, output: Path) -> None:
    """Kill DVC alone (not its process group: `kill PID`, not Ctrl-C) and check that its `vkt` child ended with it
    and wrote nothing into `output` afterwards."""
    children = vkt_children(process)
    assert children, "no vkt command was running under dvc repro"
    process.send_signal(how)
    process.wait(timeout=30)
    killed = time.time_ns() + 500_000_000  # a write the signal met mid-call may end a moment later
    deadline = time.monotonic() + 5
    while any(not ended(child) for child in children) and time.monotonic() < deadline:
        time.sleep(0.05)
    alive = [child for child in children if not ended(child)]
    for child in alive:  # do not leave it running (and writing into the copy) whatever happens next
        with contextlib.suppress(psutil.Error):
            child.kill()
    assert not alive, f"`vkt` ran on after dvc repro was killed with {how.name}: pids {[c.pid for c in alive]}"
    late = [str(p) for p in output.rglob("*") if p.stat().st_mtime_ns > killed]
    assert not late, f"written after dvc repro was killed with {how.name}, by the vkt it left running: {late}"


def files(folder: Path) -> dict[str, Path]:
    return {str(p.relative_to(folder)): p for p in sorted(folder.rglob("*")) if p.is_file()}


def same_bytes(ours: Path, reference: Path, skip: tuple[str, ...] = ()) -> None:
    mine, theirs = files(ours), files(reference)
    assert sorted(mine) == sorted(theirs), "the resumed output holds other files than the uninterrupted one"
    differ = [n for n in mine if Path(n).name not in skip and mine[n].read_bytes() != theirs[n].read_bytes()]
    assert not differ, f"bytes differ from the uninterrupted run: {differ}"


def clean_status(folder: Path, stage: str) -> None:
    status = run(folder, "dvc", "status", stage)
    assert "changed" not in status, f"dvc status {stage}: not up to date after its repro:\n{status}"


@pytest.mark.slow
@pytest.mark.sim
def test_a_killed_prepare_resumes_under_dvc_repro_and_a_changed_one_starts_again(tmp_path):
    """prepare@kuka (4 demonstrations) killed (`kill PID` of dvc) after two: the rerun keeps those two files as
    they are, records the rest, and ends byte for byte as an uninterrupted `dvc repro`. Then fewer demonstrations:
    the stage records again from the start, says why, and leaves no episode of the old settings behind."""

    def four(raw):
        raw["environments"]["kuka"]["demos_per_task"] = 4

    killed, whole = workspace(tmp_path / "killed", four), workspace(tmp_path / "whole", four)
    uninterrupted = start(whole, "dvc", "repro", PREPARE)  # beside the killed one
    dvc = start(killed, "dvc", "repro", PREPARE)
    wait_for(lambda: (killed / KUKA / "episode_000001.h5").is_file(), "two finished episodes", process=dvc)
    kill_dvc(dvc, signal.SIGTERM, killed / KUKA)
    finished = {p.name: (p.stat().st_ino, p.stat().st_mtime_ns) for p in (killed / KUKA).glob("episode_*.h5")}
    assert 2 <= len(finished) < 4, f"not killed mid-way: {sorted(finished)}"

    log = run(killed, "dvc", "repro", PREPARE)
    assert f"prepare kuka: resuming {KUKA} after its {len(finished)} finished episodes" in log, log[-3000:]
    for name, stat in finished.items():  # kept, not recorded again
        path = killed / KUKA / name
        assert (path.stat().st_ino, path.stat().st_mtime_ns) == stat, f"{name} was written again"
    assert uninterrupted.wait(timeout=600) == 0, (tmp_path / "whole.log").read_text()[-3000:]
    same_bytes(killed / KUKA, whole / KUKA)
    clean_status(killed, PREPARE)

    params = killed / "params.yaml"
    raw = yaml.safe_load(params.read_text())
    raw["environments"]["kuka"]["demos_per_task"] = 3
    params.write_text(yaml.safe_dump(raw, sort_keys=False))
    log = run(killed, "dvc", "repro", PREPARE)
    assert (
        f"prepare kuka: recording {KUKA} again from the start: its episodes were recorded with other settings "
        "(environment.demos_per_task: 4 -> 3)"
    ) in log, log[-3000:]
    episodes = [f"episode_{i:06d}.h5" for i in range(3)]
    assert sorted(files(killed / KUKA)) == [*episodes, "prepare.json"]
    assert json.loads((killed / KUKA / "prepare.json").read_text())["finished"] is True
    clean_status(killed, PREPARE)


@pytest.fixture(scope="module")
def kuka_data(tmp_path_factory) -> Path:
    """data/kuka of the smoke profile, recorded once for the pretraining tests."""
    folder = workspace(tmp_path_factory.mktemp("data") / "repo")
    run(folder, "vkt", "prepare", "kuka")
    return folder / KUKA


def pretraining(folder: Path, data: Path, steps: int) -> Path:
    """A copy whose BCT run on Kuka trains `steps` steps with a checkpoint every 10, on `data` (pretrain's
    other data folders are empty: `dvc repro -s` runs the one stage)."""

    def edit(raw):
        # keep_steps [6] stays (a policy uses step 6); every checkpoint on a log row, as the trainer does not
        # checkpoint the window a metrics row averages
        raw["pretrain"]["train"] |= {"steps": steps, "checkpoint_every": 10, "log_every": 2}

    workspace(folder, edit)
    shutil.copytree(data, folder / KUKA)
    held_out = Path("data") / "validation" / "kuka"  # prepare's held-out split: the run's learning curve
    shutil.copytree(data.parent / "validation" / "kuka", folder / held_out)
    for env in ("aloha", "metaworld", "calvin"):
        (folder / "data" / env).mkdir()
    return folder


def kill_after_first_checkpoint(folder: Path, how: signal.Signals = signal.SIGTERM) -> int:
    dvc = start(folder, "dvc", "repro", "-s", PRETRAIN)
    checkpoints = folder / BCT / "checkpoints"
    wait_for(lambda: any(checkpoints.glob("step_*")), "the first checkpoint", process=dvc)
    kill_dvc(dvc, how, folder / BCT)
    steps = sorted(int(p.name.removeprefix("step_")) for p in checkpoints.glob("step_*"))
    return steps[-1]


def metrics_without_timings(run_folder: Path) -> list[dict]:
    rows = json.loads((run_folder / "metrics.json").read_text())
    return [{k: v for k, v in row.items() if k != "samples_per_second"} for row in rows]


def same_training_state(ours: Path, reference: Path) -> None:
    """Optimizer, scheduler and torch RNG states equal. Python's and NumPy's global RNGs, which the checkpoint
    keeps too, differ between any two processes (nothing seeds them; training draws nothing from them)."""
    import torch

    def equal(a, b) -> bool:
        if isinstance(a, torch.Tensor):
            return isinstance(b, torch.Tensor) and a.shape == b.shape and bool(torch.equal(a, b))
        if isinstance(a, dict):
            return isinstance(b, dict) and a.keys() == b.keys() and all(equal(a[k], b[k]) for k in a)
        if isinstance(a, list | tuple):
            return isinstance(b, list | tuple) and len(a) == len(b) and all(map(equal, a, b))
        return a == b

    mine, theirs = (torch.load(path, weights_only=False) for path in (ours, reference))
    for state in (mine, theirs):
        del state["rng"]["python"], state["rng"]["numpy"]
    assert equal(mine, theirs), f"{ours.parent.name}/training_state.pt differs from the uninterrupted run's"


@pytest.mark.slow
@pytest.mark.sim
def test_a_killed_pretrain_resumes_under_dvc_repro_with_the_weights_of_an_uninterrupted_run(tmp_path, kuka_data):
    """pretrain@bct_specialized_kuka (120 steps) killed after its first checkpoint: the rerun resumes from that
    checkpoint (the trainer's log says so) and ends with the weights, optimizer state and metrics of an
    uninterrupted `dvc repro` beside it."""
    killed = pretraining(tmp_path / "killed", kuka_data, steps=120)
    whole = pretraining(tmp_path / "whole", kuka_data, steps=120)
    uninterrupted = start(whole, "dvc", "repro", "-s", PRETRAIN)  # beside the killed one
    step = kill_after_first_checkpoint(killed)
    assert 6 <= step < 120, f"not killed mid-way: last checkpoint at step {step}"

    log = run(killed, "dvc", "repro", "-s", PRETRAIN)
    assert f"resuming {BCT} from step {step}" in log, log[-3000:]
    assert "starting fresh" not in log
    assert uninterrupted.wait(timeout=600) == 0, (tmp_path / "whole.log").read_text()[-3000:]
    same_bytes(killed / BCT, whole / BCT, skip=("metrics.json", "training_state.pt"))  # weights: every byte
    for state in (killed / BCT).glob("checkpoints/*/training_state.pt"):
        same_training_state(state, whole / state.relative_to(killed))
    assert metrics_without_timings(killed / BCT) == metrics_without_timings(whole / BCT)
    clean_status(killed, PRETRAIN)


@pytest.mark.slow
@pytest.mark.sim
def test_a_params_change_under_dvc_repro_trains_again_from_the_start_and_says_why(tmp_path, kuka_data):
    """Killed, then pretrain.train.steps changed: the trainer refuses the checkpoint (ResumeMismatch) and the
    stage starts fresh instead of failing. Finished, then a field a resume may change (log_every): DVC reruns the
    finished stage, and it trains again rather than keep weights it has no way to tell are current."""
    folder = pretraining(tmp_path / "repo", kuka_data, steps=120)
    step = kill_after_first_checkpoint(folder)
    params = folder / "params.yaml"
    raw = yaml.safe_load(params.read_text())
    raw["pretrain"]["train"]["steps"] = 30
    params.write_text(yaml.safe_dump(raw, sort_keys=False))

    log = run(folder, "dvc", "repro", "-s", PRETRAIN)
    assert (
        "pretrain bct_specialized_kuka: its settings changed (the checkpoint at step "
        f"{step} was trained with steps=120; the config now says steps=30): training again from the start"
    ) in log, log[-3000:]
    assert f"resuming {BCT}" not in log
    checkpoints = sorted(p.name for p in (folder / BCT / "checkpoints").iterdir())
    assert checkpoints == ["step_000006", "step_000020", "step_000030"]
    record = json.loads((folder / BCT / "checkpoints" / "step_000030" / "checkpoint.json").read_text())
    assert record["config"]["train"]["steps"] == 30
    assert [row["step"] for row in json.loads((folder / BCT / "metrics.json").read_text())] == list(range(2, 31, 2))
    clean_status(folder, PRETRAIN)

    raw["pretrain"]["train"]["log_every"] = 10
    params.write_text(yaml.safe_dump(raw, sort_keys=False))
    log = run(folder, "dvc", "repro", "-s", PRETRAIN)
    assert (
        "pretrain bct_specialized_kuka: it had finished, and DVC reruns a finished stage only when its code, "
        "inputs or parameters changed: training again from the start"
    ) in log, log[-3000:]
    rows = json.loads((folder / BCT / "metrics.json").read_text())  # and each checkpoint's held-out errors
    assert [row["step"] for row in rows if "loss" in row] == [10, 20, 30]
    clean_status(folder, PRETRAIN)


@pytest.mark.slow
@pytest.mark.sim
def test_a_stage_command_ends_with_its_dvc_repro(tmp_path):
    """dvc repro killed with SIGKILL (it cannot pass anything on): its `vkt` child ends within seconds."""
    folder = workspace(tmp_path / "repo")
    dvc = start(folder, "dvc", "repro", PREPARE)
    # killed once vkt runs its own code (an episode is written), not in the interpreter's start-up
    wait_for(lambda: (folder / KUKA / "episode_000000.h5").is_file(), "the first episode", process=dvc)
    kill_dvc(dvc, signal.SIGKILL, folder / KUKA)


def test_evaluate_keeps_only_the_repeats_of_the_same_settings(tmp_path, monkeypatch, caplog):
    """The evaluate stage in process (the protocol a stand-in): a killed evaluation resumes with its finished repeats;
    other settings are refused outside DVC and start again under it (a changed execution, another fit of the
    policy, the policy's own number of repeats), as does a finished evaluation that DVC reruns."""
    from vkt_pipeline.params import Params
    from vkt_pipeline.stages import evaluate as stage

    monkeypatch.chdir(tmp_path)
    raw = smoke()
    raw["environments"]["kuka"]["eval_repeats"] = 3
    params = Params.parse(raw)
    policy = Path("runs/policies/vkt_specialized-kuka")
    policy.mkdir(parents=True)
    (policy / "policy.json").write_text('{"method": "vkt"}')
    runs, fail_at = [], []

    def protocol(params, env, folder, episodes, start_seed, workers=None):
        if len(runs) in fail_at:
            raise KeyboardInterrupt  # as a kill would stop it
        runs.append(start_seed)
        return EvaluationRecord("success_rate", 0.5, details={"execute": params.execution.execute})

    monkeypatch.setattr(stage, "run_protocol", protocol)
    monkeypatch.setattr(stage, "held_out_errors", lambda params, folder, env: {"episodes": []})  # no real policy
    monkeypatch.setattr(stage, "git_revision", lambda: "test")
    records = Path("results/eval/vkt_specialized-kuka")

    def evaluate(**options):
        runs.clear()
        caplog.clear()
        with caplog.at_level(logging.INFO, logger=stage.__name__):
            stage.evaluate(params, "vkt_specialized-kuka", **options)
        return len(runs)

    fail_at.append(1)
    with pytest.raises(KeyboardInterrupt):
        evaluate(restart_if_changed=True)
    (records / ".repeat_1.abc.json").write_text("{")  # what a kill in the middle of a write leaves
    first = (records / "repeat_0.json").read_bytes()
    assert json.loads((records / "evaluate.json").read_text())["finished"] is False
    fail_at.clear()
    assert evaluate(restart_if_changed=True) == 2  # runs 1 and 2: run 0 is kept
    assert (records / "repeat_0.json").read_bytes() == first
    assert "keeping its 1 finished repeats" in caplog.text
    kept = ["evaluate.json", "held_out.json", "repeat_0.json", "repeat_1.json", "repeat_2.json"]
    assert sorted(p.name for p in records.iterdir()) == kept
    assert evaluate() == 0  # outside DVC a finished evaluation is kept

    changed = Params.parse({**raw, "execution": {"execute": 2}})
    with pytest.raises(ValueError, match=r"other settings \(execution\.execute: 4 -> 2\).*--fresh"):
        stage.evaluate(changed, "vkt_specialized-kuka")
    params = changed
    assert evaluate(restart_if_changed=True) == 3
    assert "again from the start: its repeats were made with other settings (execution.execute: 4 -> 2)" in caplog.text
    assert json.loads((records / "repeat_0.json").read_text())["details"]["execute"] == 2

    (policy / "policy.json").write_text('{"method": "vkt", "refitted": true}')
    assert evaluate(restart_if_changed=True) == 3
    assert "other settings (policy: " in caplog.text
    assert evaluate(restart_if_changed=True) == 3
    assert "it was complete, and DVC reruns a complete stage only when" in caplog.text
    assert evaluate(fresh=True) == 3

    raw["policies"]["vkt_specialized-kuka"]["eval_repeats"] = 1  # its own count, below its environment's 3
    params = Params.parse({**raw, "execution": {"execute": 2}})
    assert evaluate(restart_if_changed=True) == 1
    assert "other settings (repeats: 3 -> 1)" in caplog.text
    assert sorted(p.name for p in records.iterdir()) == ["evaluate.json", "held_out.json", "repeat_0.json"]


def test_prepare_records_what_its_episodes_depend_on_and_no_evaluation_setting():
    """An evaluation setting changed: the same recording settings, so the same prepare.json and episodes, and DVC
    sees data/<env> unchanged (nothing downstream trains again)."""
    from vkt_pipeline.params import Params
    from vkt_pipeline.stages.prepare import recording_settings

    raw = smoke()
    before = recording_settings(Params.parse(raw), "kuka")
    raw["environments"]["kuka"] |= {"eval_episodes": 9, "eval_repeats": 4, "eval_max_steps": 3}
    assert recording_settings(Params.parse(raw), "kuka") == before
    raw["environments"]["kuka"] |= {"validation_demos_per_task": 2, "validation_steps": 3}  # the held-out split's
    assert recording_settings(Params.parse(raw), "kuka") == before
    held_out = recording_settings(Params.parse(raw), "kuka", held_out=True)
    assert held_out["seeds"] == "validation" and held_out["environment"]["demos_per_task"] == 2
    raw["environments"]["kuka"]["demos_per_task"] = 9
    assert recording_settings(Params.parse(raw), "kuka")["environment"]["demos_per_task"] == 9


def test_a_refused_head_resume_leaves_the_run_s_normalisation_and_fresh_starts_again(tmp_path, make_episode):
    """vkt_heads.fit_head saves the action normalisation after training: a resume the trainer refuses (another
    config) leaves the run's own in place; fresh=True trains again and saves the new one."""
    import torch

    from vkt_data import ActionNormalisation, ChainSamples, EpisodeStore, InstructionTokens, SampleConfig
    from vkt_data.normalisation import NORMALISATION_FILE
    from vkt_data.store import write_episode
    from vkt_heads import DeployedVKT, fit_head, paper_head
    from vkt_model import VisualKinematicsTransformer, preset
    from vkt_train import ResumeMismatch, TrainConfig, latest_checkpoint

    for i in range(2):
        write_episode(tmp_path / "data", i, make_episode(seed=i, steps=6, cameras=1, size=32, n_points=16))
    samples = ChainSamples(EpisodeStore(tmp_path / "data"), SampleConfig(horizon=4, image_size=32), InstructionTokens())

    def model(shift: float) -> DeployedVKT:
        torch.manual_seed(0)
        backbone = VisualKinematicsTransformer(preset("smoke"))
        mean, std = ActionNormalisation.of([samples]).mean, ActionNormalisation.of([samples]).std
        normalisation = ActionNormalisation(tuple(tuple(m + shift for m in row) for row in mean), std)
        action_dim = int(samples.actions_per_episode[0].shape[-1])
        return DeployedVKT(backbone, paper_head(backbone.config.dim, action_dim, 4), normalisation)

    run = tmp_path / "head"
    config = TrainConfig(steps=2, batch_size=4, warmup_steps=1, checkpoint_every=2, log_every=1)
    fit_head(model(0.0), [samples], config, run)
    saved = (run / NORMALISATION_FILE).read_bytes()
    longer = TrainConfig(steps=3, batch_size=4, warmup_steps=1, checkpoint_every=3, log_every=1)
    with pytest.raises(ResumeMismatch, match="steps=2"):
        fit_head(model(1.0), [samples], longer, run)
    assert (run / NORMALISATION_FILE).read_bytes() == saved
    fit_head(model(1.0), [samples], longer, run, fresh=True)
    assert (run / NORMALISATION_FILE).read_bytes() != saved and latest_checkpoint(run).name == "step_000003"
