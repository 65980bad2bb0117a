"""Where every stage reads and writes, relative to the repository root (the folder holding params.yaml)."""

from __future__ import annotations

from pathlib import Path

DATA = Path("data")
RUNS = Path("runs")
RESULTS = Path("results")
REPORTS = Path("reports")


def data_dir(env: str) -> Path:
    return DATA / env


def pretrain_dir(run: str) -> Path:
    return RUNS / "pretrain" / run


def policy_dir(policy: str) -> Path:
    return RUNS / "policies" / policy


def eval_record(policy: str, run: int) -> Path:
    return RESULTS / "eval" / policy / f"run_{run}.json"


RESULTS_CSV = RESULTS / "results.csv"
