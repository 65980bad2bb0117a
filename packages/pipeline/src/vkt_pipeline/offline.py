"""The offline companions of the success tables, declared as `tables.Table`s: held-out errors
(`vkt_pipeline.held_out`) beside Table 1 and each ablation, and the forecast chains' EMD per forecast step.

A proxy, not the paper's metric (the paper measures held-out action L1 on Open-X only, Sec. 4.4): lower is better;
success stays the headline. Action L1 is in the environment's z units, the same for every policy; chain EMD in
pixels of the model's input image, for VKT backbones only (BCT and the image-free reference forecast no chain).
Cells are as the success tables': the mean over training seeds (+- the std over seeds), with the hierarchical
bootstrap over training seeds, then held-out episodes.
"""

from __future__ import annotations

from vkt_pipeline.metrics import ACTION_L1, CHAIN_EMD, chain_emd_step
from vkt_pipeline.results_csv import PAPER_ENVS, Results, image_free, plain, targets_ablation
from vkt_pipeline.tables import AGENTS, IMAGE_FREE_TITLE, Column, Measure, Row, Table, declare

DIGITS = 3
WHAT = (
    "Held-out errors, an offline proxy (lower is better; not the paper's metric, which is success, except on "
    "Open-X): action L1 in the environment's z units on held-out demonstrations, and the forecast chains' EMD in "
    "pixels of the model's input"
)
TABLE_1_ROWS = [
    *(Row((a, m.upper()), plain(m, a)) for a, m in AGENTS),
    Row(("reference", IMAGE_FREE_TITLE), image_free),
]
A1_ROWS = [
    Row(("BCT",), plain("bct", "general")),
    Row(("VKT full chain",), plain("vkt", "general")),
    Row(("VKT end effector",), plain("vkt", "general", chain="end_effector")),
]
A2_ROWS = [
    Row(("single view",), plain("vkt", "specialized", variant="single_view")),
    Row(("multi view",), plain("vkt", "specialized")),
]
CHAMFER_ROWS = [Row(("EMD",), plain("vkt", "general")), Row(("Chamfer",), plain("vkt", "general", chamfer=True))]
KUKA_ROWS = [*TABLE_1_ROWS[:2], TABLE_1_ROWS[-1]]  # specialized agents only, and the reference


def targets_rows(results: Results) -> list[Row]:
    """Specialized VKT on Meta-World: samples.targets, then each run that overrides them (tables'
    forecast-target table)."""
    kinds = sorted({r["targets"] for r in results.rows if r["env"] == PAPER_ENVS["rlbench"] and r["targets"]})
    rows = [Row(("samples.targets",), plain("vkt", "specialized"))]
    return rows + [Row((f"{kind} (the run's targets)",), targets_ablation(kind)) for kind in kinds]


TABLE_1_ENVS = list(PAPER_ENVS.values())
SPECS = {  # companion of table -> (title, its rows, the environments (ours) it covers)
    "table1": ("Table 1 (BCT vs VKT)", lambda results: TABLE_1_ROWS, TABLE_1_ENVS),
    "table_a1": ("Table A1 (full chain vs end effector)", lambda results: A1_ROWS, TABLE_1_ENVS),
    "table_a2": ("Table A2 (single vs multi view)", lambda results: A2_ROWS, [PAPER_ENVS["rlbench"]]),
    "table_chamfer": ("EMD vs Chamfer (general VKT)", lambda results: CHAMFER_ROWS, TABLE_1_ENVS),
    "table_forecast_targets": ("forecast targets (specialized VKT)", targets_rows, [PAPER_ENVS["rlbench"]]),
    "table_real_robot": ("the real-robot stand-in (Kuka)", lambda results: KUKA_ROWS, ["kuka"]),
}


def held_out_table(results: Results, name: str) -> Table:
    """The offline companion of table `name` (SPECS): per environment, action L1 and chain EMD."""
    title, rows, envs = SPECS[name]
    rows = rows(results)
    measures = [
        Measure(Column(f"{env} {unit}", digits=DIGITS), env, metric)
        for env in envs
        for metric, unit in ((ACTION_L1, "L1"), (CHAIN_EMD, "EMD (px)"))
    ]
    header = ("agent", "method") if len(rows[0].labels) == 2 else ("row",)
    return declare(
        results,
        rows,
        measures,
        name=f"{name}_held_out",
        title=f"Beside {title}",
        caption=f"Held-out errors beside {title}. {WHAT}; mean $\\pm$ std over training seeds.",
        label=f"tab:held-out-{name.replace('_', '-')}",
        row_header=header,
        column_header="error",
    )


def emd_steps_table(results: Results, horizon: int) -> Table:
    """Every VKT backbone's forecast EMD (pixels) per forecast step t = 0..T-1, on each environment with held-out
    chains."""
    backbones = [*TABLE_1_ROWS[1:4:2], *A1_ROWS[2:], A2_ROWS[0], CHAMFER_ROWS[1], *targets_rows(results)[1:]]
    rows = [
        Row((" ".join(row.labels), env), row.select, env=env)
        for row in backbones
        for env in sorted({r["env"] for r in results.rows if r["metric"] == CHAIN_EMD and row.select(r)})
    ]
    measures = [Measure(Column(f"t={t}", digits=DIGITS), "", chain_emd_step(t)) for t in range(horizon)]
    return declare(
        results,
        rows,
        measures,
        name="table_held_out_emd_steps",
        title="Chain EMD (px) per forecast step",
        caption=f"Forecast chains' held-out EMD (pixels of the model's input) per forecast step. {WHAT}.",
        label="tab:held-out-emd-steps",
        row_header=("backbone", "environment"),
        wide=True,
    )


def companions(results: Results, horizon: int) -> list[Table]:
    """Every offline companion, in SUMMARY's order: beside each success table, then the per-step chain EMD."""
    return [*(held_out_table(results, name) for name in SPECS), emd_steps_table(results, horizon)]
