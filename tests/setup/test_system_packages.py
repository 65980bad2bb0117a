"""scripts/system_packages.py, which `make setup` runs first: off Debian, or without root, it names what is missing
and what each is for and exits 0; on Debian as root it apt-gets the missing packages. The system's own tools are
replaced by fakes on a PATH of their own (an empty loader cache, a dpkg-query that knows no package, an apt-get
that only logs), so nothing is installed and nothing is found."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import pytest

SCRIPT = Path(__file__).parents[2] / "scripts" / "system_packages.py"
NEEDS = ("OSMesa", "EGL", "pdflatex")
PURPOSES = ("MUJOCO_GL=osmesa", "MUJOCO_GL=egl", "tests/pipeline/test_latex_tables.py")
DEBIAN = ("libosmesa6", "libegl-mesa0", "libgl1-mesa-dri", "texlive-latex-recommended")


def fake(bin_dir: Path, name: str, body: str) -> None:
    path = bin_dir / name
    path.write_text(f"#!/bin/sh\n{body}\n")
    path.chmod(0o755)


@pytest.fixture
def bin_dir(tmp_path) -> Path:
    """A PATH with an ldconfig whose cache is empty and nothing else."""
    path = tmp_path / "bin"
    path.mkdir()
    fake(path, "ldconfig", "exit 0")
    return path


def run(bin_dir: Path, *args: str) -> subprocess.CompletedProcess:
    env = {k: v for k, v in os.environ.items() if k != "LD_LIBRARY_PATH"} | {"PATH": str(bin_dir)}
    return subprocess.run([sys.executable, str(SCRIPT), *args], env=env, capture_output=True, text=True, timeout=60)


def debian(bin_dir: Path, apt_status: int = 0) -> Path:
    """Fake dpkg-query (no package installed) and apt-get (logs its arguments, exits `apt_status`)."""
    log = bin_dir.parent / "apt-get.log"
    fake(bin_dir, "dpkg-query", "exit 1")
    fake(bin_dir, "apt-get", f'echo "$*" >> {log}; exit {apt_status}')
    return log


def assert_names_every_need(out: str) -> None:
    missing = [line for line in out.splitlines() if line.startswith("missing: ")]
    assert len(missing) == len(NEEDS), out
    for line, need, purpose in zip(missing, NEEDS, PURPOSES, strict=True):
        assert need in line and purpose in line, line
    assert "setup goes on" in out


def test_off_debian_it_names_what_is_missing_and_goes_on(bin_dir):
    done = run(bin_dir)
    assert done.returncode == 0, done.stderr
    assert_names_every_need(done.stdout)
    assert "installing" not in done.stdout


def test_report_installs_nothing_on_debian(bin_dir):
    log = debian(bin_dir)
    done = run(bin_dir, "report")
    assert done.returncode == 0, done.stderr
    assert not log.exists()
    assert_names_every_need(done.stdout)


@pytest.mark.skipif(os.geteuid() != 0, reason="installs only as root (or with password-less sudo)")
def test_as_root_on_debian_it_apt_gets_the_missing_packages(bin_dir):
    log = debian(bin_dir)
    done = run(bin_dir)
    assert done.returncode == 0, done.stderr
    update, install = log.read_text().splitlines()
    assert update == "update -qq"
    assert install.startswith("install -y -qq ") and set(DEBIAN) <= set(install.split())
    assert_names_every_need(done.stdout)  # the fake apt-get installed nothing


@pytest.mark.skipif(os.geteuid() != 0, reason="installs only as root (or with password-less sudo)")
def test_a_failing_apt_get_does_not_stop_setup(bin_dir):
    debian(bin_dir, apt_status=100)
    done = run(bin_dir)
    assert done.returncode == 0, done.stderr
    assert "apt-get failed" in done.stdout
    assert_names_every_need(done.stdout)


def test_an_unknown_mode_is_refused(bin_dir):
    done = run(bin_dir, "instal")
    assert done.returncode == 2
    assert "invalid choice: 'instal'" in done.stderr
