"""End to end: the smoke profile's `dvc repro` in a temporary copy produces every table and figure, and Table 1's
numbers are the evaluation records' all the way through (records -> results.csv -> table1.tex and SUMMARY.md)."""

from __future__ import annotations

import csv
import json
import os
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

ROOT = Path(__file__).resolve().parents[2]
TABLE_1_ENVS = {"calvin": (1.0, 2), "metaworld": (100.0, 1), "aloha": (100.0, 1)}  # paper's order: scale, digits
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
    (tmp_path / "data" / "imported").mkdir(parents=True)  # in git, as every pretrain stage depends on it (dvc.yaml)
    shutil.copy(ROOT / "data" / "imported" / "README.md", tmp_path / "data" / "imported")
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
    check_table_1_numbers(tmp_path)
    status = run("dvc", "status").stdout
    assert "changed" not in status  # everything is up to date after one repro


def check_table_1_numbers(root: Path) -> None:
    """Each Table 1 cell, computed here from the evaluation records (results/eval/POLICY/run_*.json): its runs'
    values are results.csv's whole-environment rows, and their mean ± sample std is what table1.tex and SUMMARY.md
    print for that agent, method and environment, each marked as one training seed's."""
    with open(root / "results" / "results.csv", newline="") as f:
        rows = [r for r in csv.DictReader(f) if r["task"] == ""]
    tex = (root / "reports" / "tables" / "table1.tex").read_text()
    body = tex.split("\\midrule", 1)[1].split("\\bottomrule", 1)[0]
    tex_rows = [[cell.strip() for cell in line.rstrip(" \\").split(" & ")] for line in body.strip().splitlines()]
    summary = (root / "reports" / "SUMMARY.md").read_text()
    policies = [(f"{m}_{a}", a, m.upper()) for a in ("specialized", "general") for m in ("bct", "vkt")]
    for row, (prefix, agent, method) in enumerate([*policies, ("image_free", "reference", "image-free")]):
        for column, (env, (scale, digits)) in enumerate(TABLE_1_ENVS.items()):
            policy = prefix + "-" + env
            records = [json.loads(p.read_text()) for p in (root / "results" / "eval" / policy).glob("run_*.json")]
            values = [r["value"] for r in sorted(records, key=lambda r: r["run"])]
            metric = records[0]["metric"]  # the headline: average_length (Calvin), success_rate
            assert values and metric == ("average_length" if env == "calvin" else "success_rate"), policy
            listed = sorted(
                (int(r["run"]), float(r["value"])) for r in rows if (r["policy"], r["metric"]) == (policy, metric)
            )
            assert listed == list(enumerate(values)), f"{policy}: results.csv {listed} vs records {values}"
            seeds = {r["train_seed"] for r in rows if r["policy"] == policy}
            assert len(seeds) == 1, seeds  # the smoke profile trains each cell once, so the cells say so
            mean, std = np.mean(values) * scale, (np.std(values, ddof=1) if len(values) > 1 else 0.0) * scale
            spread = f" $\\pm$ {std:.{digits}f}" if len(values) > 1 else ""  # one run: the mean alone
            shown = tex_rows[row][2 + 2 * column]
            assert shown == f"{mean:.{digits}f}{spread}$^\\dagger$", (policy, tex_rows[row])
            (line,) = [line for line in summary.splitlines() if f"({env}) | {agent} | {method} |" in line]
            cells = line.split(" | ")  # environment, agent, method, mean ± std, interval, seeds × runs, paper
            assert cells[3] == f"{mean:.{digits}f}" + spread.replace(" $\\pm$", " ±"), (policy, line)
            assert cells[4].endswith("(one seed)") and cells[5] == f"1 × {len(values)}", (policy, line)
