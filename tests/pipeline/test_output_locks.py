"""Two runs at once on one output folder: the second refuses in one line naming the first (pid, host, start time),
and leaves the folder as it was; the lock of a run that died (SIGKILL, a requeued Slurm task's predecessor) is taken
over. The lock lives outside every DVC output."""

from __future__ import annotations

import json
import logging
import os
import signal
import socket
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import pytest

from helpers.toy_env import GoalExpert, register_toy, toy_params
from vkt_data.store import write_episode
from vkt_envs.recording import expert_rollout, record_tasks
from vkt_pipeline.cli import main

ROOT = Path(__file__).resolve().parents[2]
TOY_COMMAND = Path(__file__).with_name("toy_command.py")


def hold(folder: str, command: str) -> subprocess.Popen:
    """Another process holding the lock of `folder` as `command` until it is ended."""
    code = f"""
        import sys, time
        from vkt_pipeline.locks import output_lock
        with output_lock({folder!r}, {command!r}):
            print("held", flush=True)
            time.sleep(600)
    """
    holder = subprocess.Popen([sys.executable, "-c", textwrap.dedent(code)], stdout=subprocess.PIPE, text=True)
    assert holder.stdout.readline() == "held\n"
    return holder


@pytest.fixture
def workspace(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    monkeypatch.delenv("RANK", raising=False)
    return tmp_path


@pytest.mark.slow
def test_two_pretrains_of_one_run_at_once_the_second_refuses_and_the_first_goes_on(workspace, monkeypatch):
    """Both went on in the same folder, the second (--fresh) deleting the first one's checkpoints under it."""
    env = register_toy(monkeypatch, workspace / "robot")()
    for index, episode in record_tasks(env, expert_rollout(GoalExpert), env.tasks, 2, seed=0, n_points=20):
        write_episode(Path("data/toy"), index, episode)
    train = {"steps": 100_000, "batch_size": 2, "warmup_steps": 0, "checkpoint_every": 2, "log_every": 2}
    raw = toy_params({})
    raw["pretrain"]["train"] = train
    (workspace / "params.yaml").write_text(json.dumps(raw))
    toy = [sys.executable, str(TOY_COMMAND)]
    first = subprocess.Popen([*toy, "pretrain", "vkt_toy"], stderr=subprocess.DEVNULL)
    try:
        checkpoints = workspace / "runs" / "pretrain" / "vkt_toy" / "checkpoints"
        deadline = time.monotonic() + 120
        while not any(checkpoints.glob("step_*")):
            assert first.poll() is None and time.monotonic() < deadline, "the first run wrote no checkpoint"
            time.sleep(0.2)
        second = subprocess.run([*toy, "pretrain", "vkt_toy", "--fresh"], capture_output=True, text=True, timeout=120)
        lines = [line for line in second.stderr.splitlines() if " vkt: " in line]
        assert second.returncode == 2 and len(lines) == 1, second.stderr[-3000:]
        assert f"vkt pretrain: runs/pretrain/vkt_toy is in use by another run: pid {first.pid} on host " in lines[0]
        assert "(vkt pretrain vkt_toy)" in lines[0]
        assert first.poll() is None and any(checkpoints.glob("step_*"))  # untouched: it trains on
    finally:
        first.kill()
        first.wait()


def test_a_second_run_on_the_same_folder_refuses_naming_the_first_and_changes_nothing(workspace, caplog):
    episodes = workspace / "data" / "aloha"
    episodes.mkdir(parents=True)
    (episodes / "episode_000000.h5").write_bytes(b"recorded by the first run")
    holder = hold("data/aloha", "vkt prepare aloha")
    try:
        with caplog.at_level(logging.ERROR, logger="vkt"), pytest.raises(SystemExit) as exit_:
            main(["prepare", "aloha", "--fresh"])  # was: deleted the first run's episodes under it
        assert exit_.value.code == 2
        (line,) = [r.getMessage() for r in caplog.records if r.name == "vkt"]
        assert line.startswith(
            f"vkt prepare: data/aloha is in use by another run: pid {holder.pid} on host {socket.gethostname()} since "
        )
        assert line.endswith(" UTC (vkt prepare aloha); it holds .locks/data+aloha.lock until it ends (wait for it, or "
                             "end it)")  # fmt: skip
        assert sorted(p.name for p in episodes.iterdir()) == ["episode_000000.h5"]
    finally:
        holder.kill()
        holder.wait()


def test_the_lock_of_a_killed_run_is_taken_over_and_a_finished_run_leaves_none(workspace, caplog):
    """SIGKILL leaves the lock file with its holder written in it; the kernel dropped the flock, so the next run
    (a rerun after `dvc repro` was killed, a requeued Slurm task on the same folder) takes it over, saying whose."""
    from vkt_pipeline.locks import lock_path, output_lock

    holder = hold("runs/pretrain/vkt_general", "vkt pretrain vkt_general")
    holder.send_signal(signal.SIGKILL)
    holder.wait()
    path = lock_path(Path("runs/pretrain/vkt_general"))
    assert json.loads(path.read_text())["pid"] == holder.pid  # left behind
    folder = Path("runs/pretrain/vkt_general")
    with caplog.at_level(logging.INFO, logger="vkt_pipeline.locks"), output_lock(folder, "vkt pretrain vkt_general"):
        assert json.loads(path.read_text())["pid"] == os.getpid()
    assert f"taking over the lock of pid {holder.pid} on host {socket.gethostname()} since " in caplog.text
    assert not path.parent.exists()  # the last run to end leaves no .locks/


def test_torchrun_ranks_leave_the_lock_to_rank_0(workspace, monkeypatch):
    from vkt_pipeline.locks import lock_path, output_lock

    folder = Path("runs/pretrain/vkt_general")
    with output_lock(folder, "vkt pretrain vkt_general"):
        monkeypatch.setenv("RANK", "1")  # another rank of the same run, under the lock rank 0 holds
        with output_lock(folder, "vkt pretrain vkt_general"):
            pass
    assert not lock_path(folder).exists()


def test_the_command_line_refuses_in_one_line_with_exit_status_2(workspace):
    holder = hold("runs/policies/vkt_general-aloha", "vkt fit-head vkt_general-aloha")
    try:
        done = subprocess.run(
            [sys.executable, "-m", "vkt_pipeline.cli", "fit-head", "vkt_general-aloha", "--fresh"],
            capture_output=True, text=True,
        )  # fmt: skip
    finally:
        holder.kill()
        holder.wait()
    lines = [line for line in done.stderr.splitlines() if " vkt: " in line]
    assert done.returncode == 2 and len(lines) == 1 and "Traceback" not in done.stderr, done.stderr
    assert f"vkt fit-head: runs/policies/vkt_general-aloha is in use by another run: pid {holder.pid} " in lines[0]


def test_the_locks_lie_outside_every_output_and_git_and_dvc_ignore_them():
    from vkt_pipeline.locks import LOCKS, lock_path

    assert lock_path(Path("data/aloha")).parts[0] == str(LOCKS) == ".locks"  # not in data/aloha, which DVC hashes
    for ignore in (".gitignore", ".dvcignore"):
        assert "/.locks/" in (ROOT / ignore).read_text().splitlines(), ignore


def test_a_file_system_without_flock_warns_and_the_run_goes_on(workspace, monkeypatch, caplog):
    """Lustre mounted without its flock option answers flock(2) with ENOSYS: every stage would stop there."""
    import errno
    import fcntl

    from vkt_pipeline.locks import lock_path, output_lock

    def no_flock(fd, operation):
        raise OSError(errno.ENOSYS, os.strerror(errno.ENOSYS))

    monkeypatch.setattr(fcntl, "flock", no_flock)
    ran = False
    with caplog.at_level(logging.WARNING), output_lock(Path("runs/pretrain/x"), "vkt pretrain x"):
        ran = True
    assert ran and "takes no locks (Function not implemented" in caplog.text
    assert not lock_path(Path("runs/pretrain/x")).exists()
