"""Stage `report`: every table (LaTeX) and figure, and reports/SUMMARY.md placing each number beside the paper's."""

from __future__ import annotations

from importlib import resources
from pathlib import Path

import yaml

from vkt_core.atomic_files import atomic_write
from vkt_core.records import read_record
from vkt_pipeline import figures, latex, offline
from vkt_pipeline.params import Params
from vkt_pipeline.results_csv import Results
from vkt_pipeline.summary import summary_markdown
from vkt_pipeline.tables import Table, paper_tables
from vkt_pipeline.workspace import REPORTS, RESULTS_CSV, openx_record


def paper_results() -> dict:
    return yaml.safe_load(resources.files("vkt_pipeline").joinpath("paper_results.yaml").read_text())


def openx_records(params: Params) -> list[dict]:
    """results/openx/<dataset>.json of every Open-X stand-in the profile runs, in params order."""
    if params.openx is None:
        return []
    missing = [n for n in params.openx.datasets if not openx_record(n).is_file()]
    if missing:
        raise FileNotFoundError(f"{openx_record(missing[0])} not found; run the openx_finetune stage first")
    return [read_record(openx_record(n)) for n in params.openx.datasets]


def _write(path: Path, text: str) -> Path:
    path.parent.mkdir(parents=True, exist_ok=True)
    with atomic_write(path) as f:
        f.write(text)
    return path


def declared_tables(
    params: Params, tasks_of_rlbench: list[str] | None = None, kuka_objects: list[str] | None = None
) -> tuple[list[Table], list[Table]]:
    """The paper's tables and their offline companions, declared on results/results.csv: what `report` writes to
    reports/tables/NAME.tex and places in SUMMARY."""
    if not RESULTS_CSV.is_file():
        raise FileNotFoundError(f"{RESULTS_CSV} not found; run the aggregate stage first")
    results, paper, openx = Results(RESULTS_CSV), paper_results(), openx_records(params)
    if tasks_of_rlbench is None:
        tasks_of_rlbench = list(params.environments["metaworld"].tasks) if "metaworld" in params.environments else []
    metaworld_targets = params.targets.get("metaworld", "stride")
    if kuka_objects is None:
        kuka_objects = sorted({r["task"] for r in results.rows if r["env"] == "kuka" and r["task"]})
    tables = paper_tables(results, paper, tasks_of_rlbench, kuka_objects, metaworld_targets, openx)
    return tables, offline.companions(results, params.samples.horizon)


def report(
    params: Params, tasks_of_rlbench: list[str] | None = None, kuka_objects: list[str] | None = None
) -> list[Path]:
    tables, companions = declared_tables(params, tasks_of_rlbench, kuka_objects)
    results = Results(RESULTS_CSV)
    out = REPORTS / "tables"
    written = [_write(out / f"{table.name}.tex", latex.render(table)) for table in [*tables, *companions]]
    summary = summary_markdown(results, params.profile, tables, companions, offline.WHAT)
    written.append(_write(REPORTS / "SUMMARY.md", summary))
    figure_dir = REPORTS / "figures"
    made = (
        figures.head_loss_curves(params, figure_dir),
        figures.length_vs_fraction(results, figure_dir),
        figures.emd_vs_chamfer(params, figure_dir),
        figures.openx_relative_precision(openx_records(params), figure_dir),
    )
    for path in made:
        if path is not None:
            written.append(path)
    shown = [
        name
        for name, p in params.policies.items()
        if params.runs[p.backbone].variant != "bct" and p.data_fraction == 1.0 and p.backbone_step is None
    ]
    written += figures.predicted_chains(params, figure_dir, shown)
    written += figures.learning_curves(params, figure_dir)
    return written
