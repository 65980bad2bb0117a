"""The Makefile's settings: MUJOCO_GL chooses the rendering backend and PYOPENGL_PLATFORM follows it; TORCH_INDEX
chooses where torch comes from, and changing it reinstalls torch. The install is watched through a fake venv whose
python only logs its arguments, so nothing is installed."""

from __future__ import annotations

import os
import subprocess
from pathlib import Path

import pytest

ROOT = Path(__file__).parents[2]


def make(*args: str, env: dict[str, str] | None = None) -> str:
    """`make -s ARGS` in the repository root; under `make test` its MAKEFLAGS (with any VAR=value) are left out."""
    env = {k: v for k, v in (env or os.environ).items() if k not in ("MAKEFLAGS", "MFLAGS", "MAKELEVEL")}
    done = subprocess.run(["make", "-s", *args], cwd=ROOT, env=env, capture_output=True, text=True, timeout=120)
    assert done.returncode == 0, done.stdout + done.stderr
    return done.stdout


@pytest.mark.parametrize(("chosen", "expected"), [(None, "osmesa osmesa"), ("egl", "egl egl")])
def test_pyopengl_platform_follows_mujoco_gl(chosen, expected):
    env = {k: v for k, v in os.environ.items() if k not in ("MUJOCO_GL", "PYOPENGL_PLATFORM")}
    if chosen:
        env["MUJOCO_GL"] = chosen
    shown = make("--eval", "show-gl: ; @echo $$MUJOCO_GL $$PYOPENGL_PLATFORM", "show-gl", env=env)
    assert shown.split() == expected.split()


@pytest.fixture
def venv(tmp_path) -> Path:
    """A venv whose python logs each call to python.log, installed (its stamp newer than every project file)."""
    venv = tmp_path / "venv"
    (venv / "bin").mkdir(parents=True)
    python = venv / "bin" / "python"
    python.write_text(f'#!/bin/sh\necho "$*" >> {tmp_path / "python.log"}\n')
    python.chmod(0o755)
    (venv / ".installed").touch()
    return venv


def setup(venv: Path, torch_index: str) -> list[str]:
    """`make setup` with `torch_index`: the pip commands that (un)installed torch; the last call is the report."""
    log = venv.parent / "python.log"
    log.unlink(missing_ok=True)
    make("setup", f"VENV={venv}", f"TORCH_INDEX={torch_index}", "SYSTEM_PACKAGES=report")
    calls = log.read_text().splitlines()
    assert calls[-1].startswith("-c import torch;") and "torch.cuda.is_available()" in calls[-1]
    return [
        call
        for call in calls[:-1]
        if call.split()[:3] in (["-m", "pip", "install"], ["-m", "pip", "uninstall"]) and call.endswith(" torch")
    ]


def test_a_changed_torch_index_reinstalls_torch_from_it(venv, tmp_path):
    index = (tmp_path / "index").as_uri()
    plain = "-m pip install -q -c constraints.txt torch"
    assert setup(venv, "") == [plain]  # a venv from before TORCH_INDEX: torch as before, nothing uninstalled
    assert setup(venv, "") == []  # installed: nothing redone
    assert setup(venv, index) == [
        "-m pip uninstall -q -y torch",
        f"-m pip install -q -c constraints.txt --index-url {index} torch",
    ]
    assert setup(venv, index) == []
    assert setup(venv, "") == ["-m pip uninstall -q -y torch", plain]
