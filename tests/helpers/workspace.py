"""A copy of the repository to run stages and `dvc repro` in: the smoke profile as params.yaml (edited as a test
needs), the packages, dvc.yaml and the profiles; commands in it run with its packages first on the path."""

from __future__ import annotations

import copy
import os
import shutil
import subprocess
import sys
from pathlib import Path

import yaml

ROOT = Path(__file__).resolve().parents[2]
BIN = Path(sys.executable).parent


def smoke() -> dict:
    """The smoke profile's parameters, complete (as `vkt profile smoke` installs them)."""
    from vkt_pipeline.profiles import load_params

    return copy.deepcopy(load_params(ROOT / "experiments" / "smoke.yaml").raw)


def workspace(folder: Path, edit=None) -> Path:
    """A copy of the repository with the smoke profile as params.yaml, changed by `edit(raw)`."""
    folder.mkdir(parents=True)
    for name in ("dvc.yaml", "experiments", ".dvc", ".dvcignore"):
        source = ROOT / name
        if source.is_dir():
            shutil.copytree(source, folder / name, ignore=shutil.ignore_patterns("tmp", "cache"))
        elif source.exists():
            shutil.copy(source, folder / name)
    (folder / "data" / "imported").mkdir(parents=True)  # in git, as every pretrain stage depends on it (dvc.yaml)
    shutil.copy(ROOT / "data" / "imported" / "README.md", folder / "data" / "imported")
    ignore = shutil.ignore_patterns("*.egg-info", "__pycache__")
    shutil.copytree(ROOT / "packages", folder / "packages", ignore=ignore)
    subprocess.run(["git", "init", "-q"], cwd=folder, check=True)
    raw = smoke()
    if edit is not None:
        edit(raw)
    (folder / "params.yaml").write_text(yaml.safe_dump(raw, sort_keys=False))
    return folder


def environment(folder: Path) -> dict:
    env = {k: v for k, v in os.environ.items() if k != "DVC_STAGE"}
    sources = sorted(str(p) for p in (folder / "packages").glob("*/src"))
    return env | {
        "PATH": f"{BIN}:{env['PATH']}",
        "PYTHONPATH": os.pathsep.join(sources),
        "OMP_NUM_THREADS": "1",
        "DVC_NO_ANALYTICS": "1",
        "DVC_SITE_CACHE_DIR": str(folder.parent / f"{folder.name}-dvc-site"),
        "SHELL": "/bin/sh",  # what DVC runs stages with where SHELL is unset (CI); Debian's is dash, which never execs
    }


def run(folder: Path, *command: str) -> str:
    """A command in the copy, to its end; returns its output (stdout and stderr)."""
    done = subprocess.run(command, cwd=folder, env=environment(folder), capture_output=True, text=True)
    output = done.stdout + done.stderr
    assert done.returncode == 0, f"{' '.join(command)} failed:\n{output[-6000:]}"
    return output
