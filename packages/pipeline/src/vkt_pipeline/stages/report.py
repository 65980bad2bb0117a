"""Stage `report`: every table (LaTeX) and figure, and reports/SUMMARY.md placing each number beside the paper's."""

from __future__ import annotations

import json
from importlib import resources
from pathlib import Path

import yaml

from vkt_pipeline import figures, tables
from vkt_pipeline.params import Params
from vkt_pipeline.tables import PAPER_ENVS, SCALE, Results, headline, on, plain
from vkt_pipeline.workspace import REPORTS, RESULTS_CSV, openx_record

STAND_INS = """| paper | here |
| --- | --- |
| Calvin D (PyBullet, Panda) | the Calvin-protocol PyBullet tabletop (`vkt_envs.calvin`), 5-task chains |
| RLBench, 17 tasks, 3 views | Meta-World v3, 17 tasks mirroring the paper's (`vkt_envs.metaworld`), 3 cameras |
| ALOHA sim cube transfer | gym-aloha `AlohaTransferCube-v0` (`vkt_envs.aloha`) |
| real Kuka iiwa pick-and-place | PyBullet Kuka iiwa + WSG50, 9 objects, 2 boxes (`vkt_envs.kuka`) |
"""


def paper_results() -> dict:
    return yaml.safe_load(resources.files("vkt_pipeline").joinpath("paper_results.yaml").read_text())


def openx_records(params: Params) -> list[dict]:
    """results/openx/<dataset>.json of every Open-X stand-in the profile runs, in params order."""
    if params.openx is None:
        return []
    missing = [n for n in params.openx.datasets if not openx_record(n).is_file()]
    if missing:
        raise FileNotFoundError(f"{openx_record(missing[0])} not found; run the openx_finetune stage first")
    return [json.loads(openx_record(n).read_text()) for n in params.openx.datasets]


def _write(path: Path, text: str) -> Path:
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(f".{path.name}")
    tmp.write_text(text)
    tmp.replace(path)
    return path


def summary_markdown(results: Results, paper: dict, profile: str) -> str:
    lines = [
        f"# Reproduction summary ({profile} profile)",
        "",
        "Every measured number beside the paper's: mean and standard deviation over evaluation runs, and a 95%",
        "percentile-bootstrap confidence interval of the mean. Success rates in percent; Calvin in average length.",
        "",
        "## Table 1",
        "",
        "| environment | agent | method | ours (mean ± std) | 95% CI | runs | paper |",
        "| --- | --- | --- | --- | --- | --- | --- |",
    ]
    for env in ("calvin", "rlbench", "aloha"):
        scale = SCALE[env]
        for agent in ("specialized", "general"):
            for method in ("bct", "vkt"):
                s = results.summary(on(PAPER_ENVS[env], plain(method, agent)), headline(PAPER_ENVS[env]))
                measured = "not run" if s.runs == 0 else f"{s.mean * scale:.2f} ± {s.std * scale:.2f}"
                ci = "" if s.runs == 0 else f"[{s.low * scale:.2f}, {s.high * scale:.2f}]"
                paper_value = paper["table1"][env][method][agent]
                where = f"{env} ({PAPER_ENVS[env]})"
                lines.append(f"| {where} | {agent} | {method.upper()} | {measured} | {ci} | {s.runs} | {paper_value} |")
    lines += ["", "## Which environment stood in for which", "", STAND_INS]
    lines += ["Baselines the paper only cites (GCBC, PerAct, ACT, MCIL) are quoted, not rerun.", ""]
    return "\n".join(lines)


def report(
    params: Params, tasks_of_rlbench: list[str] | None = None, kuka_objects: list[str] | None = None
) -> list[Path]:
    if not RESULTS_CSV.is_file():
        raise FileNotFoundError(f"{RESULTS_CSV} not found; run the aggregate stage first")
    results, paper, openx = Results(RESULTS_CSV), paper_results(), openx_records(params)
    out = REPORTS / "tables"
    if tasks_of_rlbench is None:
        tasks_of_rlbench = list(params.environments["metaworld"].tasks) if "metaworld" in params.environments else []
    if kuka_objects is None:
        kuka_objects = sorted({r["task"] for r in results.rows if r["env"] == "kuka" and r["task"]})
    written = [
        _write(out / "table1.tex", tables.table_1(results, paper)),
        _write(out / "table_a1.tex", tables.table_a1(results, paper)),
        _write(out / "table_a2.tex", tables.table_a2(results, paper)),
        _write(out / "table_a3.tex", tables.table_a3(results, paper)),
        _write(out / "table_a4.tex", tables.table_a4(results, paper, tasks_of_rlbench)),
        _write(out / "table_a5.tex", tables.table_a5(results, paper)),
        _write(out / "table_real_robot.tex", tables.table_real_robot(results, paper, kuka_objects)),
        _write(out / "table_openx.tex", tables.table_openx(openx)),
        _write(REPORTS / "SUMMARY.md", summary_markdown(results, paper, params.profile)),
    ]
    figure_dir = REPORTS / "figures"
    made = (
        figures.head_loss_curves(params, figure_dir),
        figures.length_vs_fraction(results, figure_dir),
        figures.emd_vs_chamfer(params, figure_dir),
        figures.openx_relative_precision(openx, figure_dir),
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
    return written
