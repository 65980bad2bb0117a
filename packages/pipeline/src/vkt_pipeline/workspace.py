"""Where every stage reads and writes, relative to the repository root (the folder holding params.yaml)."""

from __future__ import annotations

from pathlib import Path

DATA = Path("data")
IMPORTED = DATA / "imported"
RUNS = Path("runs")
RESULTS = Path("results")
REPORTS = Path("reports")


def data_dir(env: str) -> Path:
    return DATA / env


def validation_dir(env: str) -> Path:
    """An environment's held-out demonstrations (prepare's validation split, from seeds of their own): what the
    held-out errors are measured on; no stage trains on them."""
    return DATA / VALIDATION / env


VALIDATION = "validation"  # data/validation/<env>: so no environment may be named so (params check it)


def imported_dir(name: str) -> Path:
    """An imported dataset's episodes (params imports.<name>). The pretrain stage depends on data/imported, the
    folder of every import, which the repository keeps (its README) so that the dependency exists with none."""
    return IMPORTED / name


IMPORT_RECORD = "import.json"  # beside an import's episodes: {"settings": ..., "finished": bool} (persistence.py)


def pretrain_dir(run: str) -> Path:
    return RUNS / "pretrain" / run


def policy_dir(policy: str) -> Path:
    return RUNS / "policies" / policy


def eval_record(policy: str, repeat: int) -> Path:
    """The record of a policy's evaluation repeat (counted over its replicates: seeds x eval_repeats)."""
    return RESULTS / "eval" / policy / f"repeat_{repeat}.json"


def held_out_record(policy: str) -> Path:
    """The held-out errors of every replicate of a policy, beside its evaluation repeats (`vkt_pipeline.held_out`)."""
    return RESULTS / "eval" / policy / "held_out.json"


def openx_data_dir(dataset: str) -> Path:
    return DATA / "openx" / dataset


def openx_pretrain_dir() -> Path:
    return RUNS / "openx" / "vkt"


def openx_finetune_dir(dataset: str, method: str) -> Path:
    return RUNS / "openx" / "finetune" / dataset / method


def openx_record(dataset: str) -> Path:
    return RESULTS / "openx" / f"{dataset}.json"


RESULTS_CSV = RESULTS / "results.csv"
EPISODES_CSV = RESULTS / "episodes.csv"  # beside it: one row per evaluated episode, the intervals' samples
