"""A killed run resumes to the weights of the uninterrupted one, bit for bit, whatever its samples are made of.

The run (tests/train/resume_child.py, a process of its own, as `vkt pretrain` is) mixes a three-view and a
one-view environment, draws random view subsets, augments, tokenises two instructions of different lengths,
reads through a loader worker and accumulates two micro-batches a step. It is killed three times: by SIGTERM
after a checkpoint, by SIGKILL inside a checkpoint's write, and by SIGKILL mid-step; each time it is started again
(the last time with no loader worker), and at the end every tensor of its weights and optimizer state equals the
uninterrupted run's.
"""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from dataclasses import replace
from pathlib import Path

import pytest
import torch
from safetensors.torch import load_file

from vkt_data import write_episode
from vkt_train import latest_checkpoint

CHILD = Path(__file__).with_name("resume_child.py")


@pytest.fixture(scope="module")
def stores(tmp_path_factory, make_episode) -> Path:
    root = tmp_path_factory.mktemp("resume-stores")
    for i in range(2):  # tasks "reach" and "grasp"; instructions of 4 and 6 words
        write_episode(root / "multi", i, make_episode(seed=i, steps=10, cameras=3, size=32, n_points=16))
        single = make_episode(seed=10 + i, steps=10, cameras=1, size=32, n_points=16, env="single")
        write_episode(root / "single", i, replace(single, instruction="lift it"))
    return root


def start(stores: Path, run: Path, variant: str, **env: str) -> subprocess.Popen:
    environment = os.environ | {"OMP_NUM_THREADS": "1"} | env
    log = (run.parent / "log").open("a")
    return subprocess.Popen(
        [sys.executable, str(CHILD), str(stores), str(run), variant], env=environment, stdout=log, stderr=log
    )


def finish(process: subprocess.Popen, run: Path) -> None:
    assert process.wait(timeout=600) == 0, (run.parent / "log").read_text()[-4000:]


def kill_when(process: subprocess.Popen, ready, how: signal.Signals, what: str) -> None:
    deadline = time.monotonic() + 300
    while not ready():
        assert process.poll() is None, f"the run ended (exit {process.returncode}) before {what}"
        assert time.monotonic() < deadline, f"timed out waiting for {what}"
        time.sleep(0.01)
    process.send_signal(how)
    process.wait(timeout=60)


def step_reached(folder: Path, step: int):
    progress = folder / "progress"
    return lambda: progress.is_file() and int(progress.read_text() or 0) >= step


def tensors(run: Path) -> dict[str, torch.Tensor]:
    last = latest_checkpoint(run)
    found = {f"weights.{k}": v for k, v in load_file(last / "model.safetensors").items()}
    state = torch.load(last / "training_state.pt", weights_only=False)
    for index, entry in state["optimizer"]["state"].items():
        found |= {f"optimizer.{index}.{k}": v for k, v in entry.items()}
    found["rng.torch"] = state["rng"]["torch"]
    return found


@pytest.mark.slow
@pytest.mark.parametrize("variant", ["vkt", "bct"])
def test_a_run_killed_three_ways_resumes_to_the_uninterrupted_weights(stores, tmp_path, variant):
    whole, killed = tmp_path / "whole", tmp_path / "killed"
    whole.mkdir(), killed.mkdir()
    uninterrupted = start(stores, whole / "run", variant)
    run = killed / "run"

    first = start(stores, run, variant)  # SIGTERM some time after the step-4 checkpoint
    kill_when(first, step_reached(killed, 4), signal.SIGTERM, "the step-4 checkpoint")
    second = start(stores, run, variant, HOLD_IN_WRITE="12")  # SIGKILL inside the step-12 checkpoint's write
    kill_when(second, (killed / "writing").is_file, signal.SIGKILL, "the write of the step-12 checkpoint")
    assert any(p.name.startswith(".step_000012.") for p in (run / "checkpoints").iterdir()), "not killed mid-write"
    third = start(stores, run, variant)  # SIGKILL mid-step, after the step-16 checkpoint
    kill_when(third, step_reached(killed, 16), signal.SIGKILL, "the step-16 checkpoint")
    finish(start(stores, run, variant, WORKERS="0"), run)  # the last leg without a loader worker
    finish(uninterrupted, whole / "run")

    log = (killed / "log").read_text()
    resumed = [int(line.rsplit(" ", 1)[1]) for line in log.splitlines() if " from step " in line]
    assert len(resumed) == 3 and resumed[0] >= 4 and resumed[1] == 8 and resumed[2] >= 16, log[-3000:]
    mine, theirs = tensors(run), tensors(whole / "run")
    assert latest_checkpoint(run).name == latest_checkpoint(whole / "run").name == "step_000024"
    assert mine.keys() == theirs.keys()
    differ = sorted(k for k in mine if not torch.equal(mine[k], theirs[k]))
    assert not differ, f"{len(differ)} of {len(mine)} tensors differ from the uninterrupted run: {differ[:5]}"
