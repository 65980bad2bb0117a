"""The offline companions of the success tables: held-out errors (`vkt_pipeline.held_out`) beside Table 1 and each
ablation, as LaTeX and as SUMMARY.md sections, and the paper's comparisons on held-out error.

A proxy, not the paper's metric (the paper measures held-out action L1 on Open-X only, Sec. 4.4): lower is better;
success stays the headline. Action L1 is in the environment's z units, the same for every policy; chain EMD in
pixels of the model's input image, for VKT backbones only (BCT and the image-free reference forecast no chain).
Cells are as the success tables': the mean over training seeds (+- the std over seeds), with the hierarchical
bootstrap over training seeds, then held-out episodes.
"""

from __future__ import annotations

from collections.abc import Callable

from vkt_pipeline.metrics import ACTION_L1, CHAIN_EMD, chain_emd_step
from vkt_pipeline.statistics import Summary, difference
from vkt_pipeline.tables import (
    IMAGE_FREE_TITLE,
    ONE_SEED,
    PAPER_ENVS,
    Results,
    booktabs,
    comparison_pairs,
    escape,
    image_free,
    on,
    plain,
)

ENVS = ("calvin", "rlbench", "aloha")  # the paper's, in Table 1's order (tables.PAPER_ENVS maps them to ours)
DIGITS = 3
WHAT = (
    "Held-out errors, an offline proxy (lower is better; not the paper's metric, which is success, except on "
    "Open-X): action L1 in the environment's z units on held-out demonstrations, and the forecast chains' EMD in "
    "pixels of the model's input"
)


def _latex(summary: Summary) -> str:
    text = summary.latex(digits=DIGITS)
    return text + ONE_SEED if summary.runs and summary.seeds == 1 else text


def _text(summary: Summary) -> str:
    if summary.runs == 0:
        return "not run"
    seeds = " (one seed)" if summary.seeds == 1 else ""
    return f"{summary.text(DIGITS)} [{summary.low:.{DIGITS}f}, {summary.high:.{DIGITS}f}]{seeds}"


def _rows(results: Results, rows: list[tuple[str, Callable]], envs, metrics) -> list[tuple[str, list[Summary]]]:
    """Each row's summaries: per environment, per metric."""
    return [
        (title, [results.summary(on(env, select), metric) for env in envs for metric in metrics])
        for title, select in rows
    ]


TABLE_1_ROWS = [
    *((f"{a.capitalize()} {m.upper()}", plain(m, a)) for a in ("specialized", "general") for m in ("bct", "vkt")),
    (IMAGE_FREE_TITLE, image_free),
]
A1_ROWS = [
    ("BCT", plain("bct", "general")),
    ("VKT full chain", plain("vkt", "general")),
    ("VKT end effector", plain("vkt", "general", chain="end_effector")),
]
A2_ROWS = [
    ("Single view", plain("vkt", "specialized", variant="single_view")),
    ("Multi view", plain("vkt", "specialized")),
]
CHAMFER_ROWS = [("EMD", plain("vkt", "general")), ("Chamfer", plain("vkt", "general", chamfer=True))]
KUKA_ROWS = [*TABLE_1_ROWS[:2], TABLE_1_ROWS[-1]]  # specialized agents only, and the reference
METRICS = (ACTION_L1, CHAIN_EMD)


def targets_rows(results: Results) -> list[tuple[str, Callable]]:
    """Specialized VKT on Meta-World: samples.targets, then each run that overrides them (tables'
    forecast-target table)."""
    env = PAPER_ENVS["rlbench"]
    kinds = sorted({r["targets"] for r in results.rows if r["env"] == env and r["targets"]})
    rows = [("samples.targets", plain("vkt", "specialized"))]
    return rows + [(f"{kind} (the run's targets)", _targets(kind)) for kind in kinds]


def _targets(kind: str) -> Callable:
    return lambda r: (
        r["method"] == "vkt" and r["variant"] == "vkt" and r["agent"] == "specialized" and r["targets"] == kind
    )


SPECS = {  # table name -> (title, its rows, the environments (ours) it covers)
    "table1": ("Table 1 (BCT vs VKT)", lambda results: TABLE_1_ROWS, [PAPER_ENVS[e] for e in ENVS]),
    "table_a1": ("Table A1 (full chain vs end effector)", lambda results: A1_ROWS, [PAPER_ENVS[e] for e in ENVS]),
    "table_a2": ("Table A2 (single vs multi view)", lambda results: A2_ROWS, [PAPER_ENVS["rlbench"]]),
    "table_chamfer": ("EMD vs Chamfer (general VKT)", lambda results: CHAMFER_ROWS, [PAPER_ENVS[e] for e in ENVS]),
    "table_forecast_targets": ("forecast targets (specialized VKT)", targets_rows, [PAPER_ENVS["rlbench"]]),
    "table_real_robot": ("the real-robot stand-in (Kuka)", lambda results: KUKA_ROWS, ["kuka"]),
}


def held_out_table(results: Results, name: str) -> str:
    """The offline companion of table `name` (SPECS) as LaTeX: per environment, action L1 and chain EMD."""
    title, rows, envs = SPECS[name]
    body = [[escape(t), *map(_latex, cells)] for t, cells in _rows(results, rows(results), envs, METRICS)]
    header = ["", *(f"{escape(env)} L1 & {escape(env)} EMD (px)" for env in envs)]
    caption = f"Held-out errors beside {title}. {WHAT}; mean $\\pm$ std over training seeds."
    return booktabs(caption, f"tab:held-out-{name.replace('_', '-')}", header, body, "l" + "rr" * len(envs))


def emd_steps_table(results: Results, horizon: int) -> str:
    """Every VKT backbone's forecast EMD (pixels) per forecast step t = 0..T-1, per environment, as LaTeX."""
    body = []
    for title, select, env in _vkt_rows(results):
        cells = [_latex(results.summary(on(env, select), chain_emd_step(t))) for t in range(horizon)]
        body.append([escape(f"{title}, {env}"), *cells])
    caption = f"Forecast chains' held-out EMD (pixels of the model's input) per forecast step. {WHAT}."
    return booktabs(caption, "tab:held-out-emd-steps", ["", *map(str, range(horizon))], body, "l" + "r" * horizon)


def _vkt_rows(results: Results) -> list[tuple[str, Callable, str]]:
    """The VKT backbones of Table 1 and the ablations, on each environment with held-out chains."""
    rows = [*TABLE_1_ROWS[1:4:2], *A1_ROWS[2:], A2_ROWS[0], CHAMFER_ROWS[1], *targets_rows(results)[1:]]
    return [
        (title, select, env)
        for title, select in rows
        for env in sorted({r["env"] for r in results.rows if r["metric"] == CHAIN_EMD and select(r)})
    ]


def summary_sections(results: Results, horizon: int) -> list[str]:
    """SUMMARY.md's held-out sections: each companion table, then the per-step chain EMD."""
    lines = [
        "## Held-out errors (offline proxy)",
        "",
        f"{WHAT}. Each cell: mean ± std over training seeds [95% hierarchical bootstrap interval over training",
        "seeds, then held-out episodes]. docs/results.md explains them.",
        "",
    ]
    for title, rows, envs in SPECS.values():
        table = []
        for row_title, cells in _rows(results, rows(results), envs, METRICS):
            table += [[row_title, env, *map(_text, cells[2 * i : 2 * i + 2])] for i, env in enumerate(envs)]
        lines += [f"### Beside {title}", "", *_markdown(["row", "environment", "action L1", "chain EMD (px)"], table)]
    steps = [
        [title, env, *(f"{results.summary(on(env, select), chain_emd_step(t)).mean:.2f}" for t in range(horizon))]
        for title, select, env in _vkt_rows(results)
    ]
    header = ["backbone", "environment", *(f"t={t}" for t in range(horizon))]
    return [*lines, "### Chain EMD (px) per forecast step, mean over seeds", "", *_markdown(header, steps)]


def held_out_comparisons(results: Results) -> list[str]:
    """The paper's comparisons on held-out error: a - b, its 95% interval and whether it excludes 0, per metric
    (action L1; chain EMD where both sides forecast chains) and environment."""
    rows = []
    for (first, second, both), a, b in comparison_pairs():
        for metric, unit in ((ACTION_L1, "action L1"), (CHAIN_EMD, "chain EMD (px)")):
            for env in ENVS:
                ours = PAPER_ENVS[env]
                sides = [results.samples(on(ours, side), metric) for side in (a, b)]
                gap = difference(*sides)
                if gap is None:
                    continue
                lower = second if gap.mean > 0 else first if gap.mean < 0 else "neither"
                # one held-out episode on a side, of one seed: its interval has no spread, so it says nothing
                few = any(sum(map(len, side.values())) < 2 for side in sides)
                excludes = "too few episodes" if few else "yes" if gap.excludes_zero else "no"
                rows.append([
                    f"{first} vs {second} ({both})", f"{env} ({ours})", unit, f"{gap.mean:+.{DIGITS}f}",
                    f"[{gap.low:+.{DIGITS}f}, {gap.high:+.{DIGITS}f}]", lower, excludes,
                ])  # fmt: skip
    return [
        "### The same comparisons on held-out error (offline proxy, lower is better)",
        "",
        "a - b of held-out action L1 (z units) and, where both forecast chains, chain EMD (pixels), with the 95%",
        "hierarchical bootstrap interval over training seeds, then held-out episodes (a side of one episode: too few",
        "to tell). Not the paper's measure.",
        "",
        *_markdown(["a vs b", "environment", "error", "a - b", "95% CI", "lower", "interval excludes 0"], rows),
    ]


def _markdown(header: list[str], rows: list[list[str]]) -> list[str]:
    return [
        "| " + " | ".join(header) + " |",
        "|" + " --- |" * len(header),
        *("| " + " | ".join(r) + " |" for r in rows),
        "",
    ]
