"""A write that runs out of space (the file size limit of `ulimit -f` here: EFBIG, as a full disk gives ENOSPC)
ends `vkt prepare` and `vkt pretrain` with one line naming the file and the space, exit status 2, and leaves no
half-written file: no h5py "Exception ignored" blocks and no crash at exit, no SafetensorError traceback."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest

from helpers.toy_env import toy_params

TESTS = Path(__file__).parents[1]  # where the child finds the helpers package
CHILD = """
import json, resource, sys
from pathlib import Path
sys.path.insert(0, sys.argv[1])
from helpers.toy_env import register_toy
from vkt_pipeline.cli import main
register_toy(type("Patch", (), {"setitem": staticmethod(dict.__setitem__)})(), Path("robot"))
*before, (limited, limit) = json.loads(sys.argv[2])
for command in before:
    main(command)
resource.setrlimit(resource.RLIMIT_FSIZE, (limit, resource.getrlimit(resource.RLIMIT_FSIZE)[1]))
main(limited)
"""


def _vkt(folder: Path, *commands) -> subprocess.CompletedProcess:
    """The commands in a process of their own with the toy environment, the last under a file size limit."""
    argv = [sys.executable, "-c", CHILD, str(TESTS), json.dumps(commands)]
    return subprocess.run(argv, cwd=folder, capture_output=True, text=True, timeout=600)


@pytest.fixture
def toy(tmp_path):
    raw = toy_params({"demos_per_task": 1, "tasks": ["reach"]})
    raw["pretrain"]["train"] = {"steps": 2, "batch_size": 2, "warmup_steps": 1}
    (tmp_path / "params.yaml").write_text(json.dumps(raw))
    return tmp_path


def _one_line(done: subprocess.CompletedProcess, command: str) -> str:
    lines = [line for line in done.stderr.splitlines() if f" vkt: vkt {command}: " in line]
    assert done.returncode == 2 and len(lines) == 1, (done.returncode, done.stderr[-3000:])
    assert "Traceback" not in done.stderr and "Exception ignored" not in done.stderr, done.stderr[-3000:]
    return lines[0].split(f" vkt: vkt {command}: ", 1)[1]


@pytest.mark.slow  # about 8 seconds: a process of its own
def test_prepare_out_of_space_names_the_episode_and_leaves_no_half_file(toy):
    limit = 8192
    done = _vkt(toy, (["prepare", "toy"], limit))  # was: 14 h5py "Exception ignored" blocks, then rc 139
    message = _one_line(done, "prepare")
    assert message.startswith("cannot write data/toy/episode_000000.h5: File too large (the file size limit, "
                              f"ulimit -f, is {limit} bytes); it needs "), message  # fmt: skip
    assert not [p.name for p in (toy / "data" / "toy").iterdir() if p.name.startswith(".episode_")]


@pytest.mark.slow  # about 20 seconds (once numba has cached the assignment): prepares, trains two steps
def test_pretrain_out_of_space_names_the_checkpoint_and_leaves_no_half_folder(toy):
    limit = 1 << 20  # above the numba cache files the assignment writes, below the weights
    done = _vkt(toy, ["prepare", "toy"], (["pretrain", "vkt_toy"], limit))  # was: a SafetensorError traceback
    message = _one_line(done, "pretrain")
    assert message.startswith("cannot write runs/pretrain/vkt_toy/checkpoints/step_000002: File too large (the file "
                              f"size limit, ulimit -f, is {limit} bytes); "), message  # fmt: skip
    assert not list((toy / "runs" / "pretrain" / "vkt_toy" / "checkpoints").glob(".step_*"))
