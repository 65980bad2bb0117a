"""End to end: the smoke profile's `dvc repro` in a temporary copy produces every table and figure."""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]
TABLES = ["table1", "table_a1", "table_a2", "table_a3", "table_a4", "table_a5", "table_real_robot", "table_openx"]


@pytest.mark.slow
@pytest.mark.sim
def test_smoke_profile_regenerates_every_table_and_figure(tmp_path):
    for name in ("params.yaml", "dvc.yaml", "experiments", ".dvc", ".dvcignore"):
        source = ROOT / name
        if source.is_dir():
            shutil.copytree(source, tmp_path / name, ignore=shutil.ignore_patterns("tmp", "cache"))
        elif source.exists():
            shutil.copy(source, tmp_path / name)
    shutil.copytree(
        ROOT / "packages", tmp_path / "packages", ignore=shutil.ignore_patterns("*.egg-info", "__pycache__")
    )
    env = {**os.environ, "PATH": f"{Path(sys.executable).parent}:{os.environ['PATH']}"}
    run = lambda *cmd: subprocess.run(cmd, cwd=tmp_path, env=env, check=True, capture_output=True, text=True)  # noqa: E731
    run("git", "init", "-q")
    run("vkt", "profile", "smoke")
    try:
        run("dvc", "repro")
    except subprocess.CalledProcessError as err:
        pytest.fail(f"dvc repro failed:\n{err.stdout[-4000:]}\n{err.stderr[-4000:]}")
    for table in TABLES:
        text = (tmp_path / "reports" / "tables" / f"{table}.tex").read_text()
        assert "\\toprule" in text and "\\bottomrule" in text
    summary = (tmp_path / "reports" / "SUMMARY.md").read_text()
    assert "| calvin (calvin) | specialized | VKT |" in summary
    figures = {p.name for p in (tmp_path / "reports" / "figures").iterdir()}
    assert {
        "head_loss_vs_pretraining_steps.png",
        "average_length_vs_data_fraction.png",
        "emd_vs_chamfer.png",
        "openx_relative_precision.png",
    } <= figures
    assert any(name.startswith("chains_vkt_general") for name in figures)
    assert (tmp_path / "results" / "results.csv").read_text().count("\n") > 20
    status = run("dvc", "status").stdout
    assert "changed" not in status  # everything is up to date after one repro
