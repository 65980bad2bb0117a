"""End to end: the smoke profile's `dvc repro` in a temporary copy produces every table and figure, and Table 1's
numbers are the evaluation records' all the way through (records -> results.csv -> table1.tex and SUMMARY.md), its
held-out errors too (held_out.json -> results.csv -> table1_held_out.tex and SUMMARY.md)."""

from __future__ import annotations

import csv
import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from helpers.workspace import workspace
from vkt_pipeline.tables import IMAGE_FREE_TITLE

TABLE_1_ENVS = {"calvin": (1.0, 2), "metaworld": (100.0, 1), "aloha": (100.0, 1)}  # paper's order: scale, digits
TABLES = ["table1", "table_a1", "table_a2", "table_a3", "table_a4", "table_a5", "table_real_robot", "table_openx"]
METHODS = [(m, a) for a in ("specialized", "general") for m in ("bct", "vkt")]  # Table 1's rows, in its order
COMPANIONS = ("table1", "table_a1", "table_a2", "table_chamfer", "table_forecast_targets", "table_real_robot")
HELD_OUT_TABLES = [*(f"{t}_held_out" for t in COMPANIONS), "table_held_out_emd_steps"]


@pytest.mark.slow
@pytest.mark.sim
def test_smoke_profile_regenerates_every_table_and_figure(tmp_path):
    root = workspace(tmp_path / "repo")  # params.yaml: the smoke profile, installed below as `vkt profile` does
    env = {**os.environ, "PATH": f"{Path(sys.executable).parent}:{os.environ['PATH']}"}
    run = lambda *cmd: subprocess.run(cmd, cwd=root, env=env, check=True, capture_output=True, text=True)  # noqa: E731
    run("vkt", "profile", "smoke")
    try:
        run("dvc", "repro")
    except subprocess.CalledProcessError as err:
        pytest.fail(f"dvc repro failed:\n{err.stdout[-4000:]}\n{err.stderr[-4000:]}")
    for table in TABLES + HELD_OUT_TABLES:
        text = (root / "reports" / "tables" / f"{table}.tex").read_text()
        assert "\\toprule" in text and "\\bottomrule" in text
    summary = (root / "reports" / "SUMMARY.md").read_text()
    assert "| Calvin (avg. length) (calvin, stand-in) | specialized | VKT |" in summary
    figures = {p.name for p in (root / "reports" / "figures").iterdir()}
    assert {
        "head_loss_vs_pretraining_steps.png",
        "average_length_vs_data_fraction.png",
        "emd_vs_chamfer.png",
        "openx_relative_precision.png",
    } <= figures
    assert any(name.startswith("chains_vkt_general") for name in figures)
    assert {f"learning_curves_{env}.png" for env in ("aloha", "metaworld", "calvin", "kuka")} <= figures
    curve = json.loads((root / "runs" / "pretrain" / "vkt_general" / "metrics.json").read_text())
    checkpoints = [r["step"] for r in curve if "held_out_chain_emd_aloha" in r]  # every checkpoint, each env
    assert checkpoints == [6, 12] and all(f"held_out_chain_emd_{e}" in curve[-1] for e in ("metaworld", "calvin"))
    assert (root / "results" / "results.csv").read_text().count("\n") > 20
    check_table_1_numbers(root)
    check_table_1_held_out_numbers(root)
    status = run("dvc", "status").stdout
    assert "changed" not in status  # everything is up to date after one repro


def check_table_1_numbers(root: Path) -> None:
    """Each Table 1 cell, computed here from the evaluation records (results/eval/POLICY/repeat_*.json): its repeats'
    values are results.csv's whole-environment rows, and their mean ± sample std is what table1.tex and SUMMARY.md
    print for that agent, method and environment, each marked as one training seed's."""
    with open(root / "results" / "results.csv", newline="") as f:
        rows = [r for r in csv.DictReader(f) if r["task"] == ""]
    tex = (root / "reports" / "tables" / "table1.tex").read_text()
    body = tex.split("\\midrule", 1)[1].split("\\bottomrule", 1)[0]
    tex_rows = [[cell.strip() for cell in line.rstrip(" \\").split(" & ")] for line in body.strip().splitlines()]
    summary = (root / "reports" / "SUMMARY.md").read_text()
    summary = summary.split("## Table 1", 1)[1].split("\n## ", 1)[0]
    policies = [(f"{m}_{a}", a, m.upper()) for a in ("specialized", "general") for m in ("bct", "vkt")]
    for row, (prefix, agent, method) in enumerate([*policies, ("image_free", "reference", IMAGE_FREE_TITLE)]):
        for column, (env, (scale, digits)) in enumerate(TABLE_1_ENVS.items()):
            policy = prefix + "-" + env
            records = [json.loads(p.read_text()) for p in (root / "results" / "eval" / policy).glob("repeat_*.json")]
            values = [r["value"] for r in sorted(records, key=lambda r: r["repeat"])]
            metric = records[0]["metric"]  # the headline: average_length (Calvin), success_rate
            assert values and metric == ("average_length" if env == "calvin" else "success_rate"), policy
            listed = sorted(
                (int(r["repeat"]), float(r["value"])) for r in rows if (r["policy"], r["metric"]) == (policy, metric)
            )
            assert listed == list(enumerate(values)), f"{policy}: results.csv {listed} vs records {values}"
            seeds = {r["train_seed"] for r in rows if r["policy"] == policy}
            assert len(seeds) == 1, seeds  # the smoke profile trains each cell once, so the cells say so
            mean, std = np.mean(values) * scale, (np.std(values, ddof=1) if len(values) > 1 else 0.0) * scale
            spread = f" $\\pm$ {std:.{digits}f}" if len(values) > 1 else ""  # one run: the mean alone
            shown = tex_rows[row][2 + 2 * column]
            assert shown == f"{mean:.{digits}f}{spread}$^\\dagger$", (policy, tex_rows[row])
            (line,) = [
                line for line in summary.splitlines() if f" ({env}, " in line and f") | {agent} | {method} |" in line
            ]
            cells = line.split(" | ")  # environment, agent, method, mean ± std, interval, seeds × repeats, paper
            assert cells[3] == f"{mean:.{digits}f}" + spread.replace(" $\\pm$", " ±"), (policy, line)
            assert cells[4].endswith("(one seed)") and cells[5] == f"1 × {len(values)}", (policy, line)


def check_table_1_held_out_numbers(root: Path) -> None:
    """Each Table 1 cell's held-out errors, computed here from results/eval/POLICY/held_out.json: the mean over the
    held-out episodes of their action L1 (and, for VKT, of their chain EMD's mean over forecast steps) is
    results.csv's environment row and what table1_held_out.tex and SUMMARY.md print; episodes.csv holds each
    episode's; the comparisons on held-out error are listed."""
    with open(root / "results" / "results.csv", newline="") as f:
        rows = [r for r in csv.DictReader(f) if r["task"] == ""]
    with open(root / "results" / "episodes.csv", newline="") as f:
        episode_rows = list(csv.DictReader(f))
    tex = (root / "reports" / "tables" / "table1_held_out.tex").read_text()
    body = tex.split("\\midrule", 1)[1].split("\\bottomrule", 1)[0]
    tex_rows = [[cell.strip() for cell in line.rstrip(" \\").split(" & ")] for line in body.strip().splitlines()]
    summary = (root / "reports" / "SUMMARY.md").read_text()
    beside = summary.split("### Beside Table 1", 1)[1].split("###", 1)[0]
    policies = [(f"{m}_{a}", a, m.upper()) for m, a in METHODS]
    for row, (prefix, agent, method) in enumerate([*policies, ("image_free", "reference", IMAGE_FREE_TITLE)]):
        for column, env in enumerate(TABLE_1_ENVS):
            policy = f"{prefix}-{env}"
            (replicate,) = json.loads((root / "results" / "eval" / policy / "held_out.json").read_text())["replicates"]
            episodes = replicate["episodes"]
            assert episodes, policy
            per_episode = {"held_out_action_l1": [e["action_l1"] for e in episodes]}
            if prefix.startswith("vkt"):
                per_episode["held_out_chain_emd"] = [np.nanmean(e["chain_emd"]) for e in episodes]
            else:
                assert all("chain_emd" not in e for e in episodes), policy  # BCT and the reference forecast none
            for k, unit in enumerate(("L1", "EMD (px)")):
                (line,) = [
                    line for line in beside.splitlines() if line.startswith(f"| {env} {unit} | {agent} | {method} |")
                ]
                cells = line.strip("| ").split(" | ")  # error, agent, method, mean ± std, interval, seeds × repeats
                if k == len(per_episode):  # no chains: not run
                    assert tex_rows[row][2 + 2 * column + k] == "--" and cells[3] == "not run", (policy, line)
                    continue
                metric, values = list(per_episode.items())[k]
                value = np.mean(values)
                (listed,) = [float(r["value"]) for r in rows if (r["policy"], r["metric"]) == (policy, metric)]
                assert np.isclose(listed, value), (policy, metric, listed, value)
                episode_values = [
                    float(r["value"]) for r in episode_rows if (r["policy"], r["metric"]) == (policy, metric)
                ]
                assert np.allclose(sorted(episode_values), sorted(values)), (policy, metric)
                assert tex_rows[row][2 + 2 * column + k] == f"{value:.3f}$^\\dagger$", (policy, tex_rows[row])
                assert cells[3] == f"{value:.3f}" and cells[4].endswith("(one seed)"), (policy, line)
    comparisons = summary.split("### The same comparisons on held-out error", 1)[1].split("##", 1)[0]
    assert "| VKT vs BCT (specialized) | calvin (calvin) | action L1 |" in comparisons
