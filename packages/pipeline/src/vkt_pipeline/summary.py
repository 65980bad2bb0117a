"""reports/SUMMARY.md: every number the tables hold, beside the paper's, with its spread and a bootstrap interval.

The Markdown renderer of `tables.Table` (LaTeX's is `vkt_pipeline.latex`): one line per cell, column by column,
or rows x columns for a table declared `wide`. Each measured cell is the mean over training seeds ± the standard
deviation over evaluation repeats, with a 95% hierarchical bootstrap interval (training seeds, then their evaluation
episodes: `vkt_pipeline.statistics`; "one seed" where one seed was trained, so the interval holds no training
variance) and the number of seeds and repeats; Open-X L1s are over validation samples instead. The image-free
reference (joints and instruction, no image) stands beside every success rate.
"""

from __future__ import annotations

from vkt_pipeline.metrics import ACTION_L1, CHAIN_EMD
from vkt_pipeline.results_csv import PAPER_ENVS, Results, comparison_pairs, on
from vkt_pipeline.statistics import Summary, difference
from vkt_pipeline.tables import SCALE, Table, provenance

STAND_INS = """| paper | here |
| --- | --- |
| Calvin D (PyBullet, Panda) | the Calvin-protocol PyBullet tabletop (`vkt_envs.calvin`), 5-task evaluation sequences |
| RLBench, 17 tasks, 3 views | Meta-World v3, 17 tasks mirroring the paper's (`vkt_envs.metaworld`), 3 cameras |
| ALOHA sim cube transfer | gym-aloha `AlohaTransferCube-v0` (`vkt_envs.aloha`) |
| real Kuka iiwa pick-and-place | PyBullet Kuka iiwa + WSG50, 9 objects, 2 boxes (`vkt_envs.kuka`) |
| Open-X, 4 datasets, hand-annotated keypoints | our 4 robots' recordings, one view, joint frames as 2D keypoints |
"""
UNITS = "Success rates in percent; Calvin in average length (consecutive subtasks solved, of 5)."


def _cells(s: Summary, scale: float, digits: int) -> list[str]:
    if s.repeats == 0:
        return ["not run", "", "0"]
    interval = f"[{s.low * scale:.{digits}f}, {s.high * scale:.{digits}f}]"
    return [
        s.text(digits, scale),
        interval + (" (one seed)" if s.seeds == 1 else ""),
        f"{s.seeds} × {s.repeats // s.seeds}" if s.repeats % s.seeds == 0 else f"{s.seeds} seeds, {s.repeats} repeats",
    ]


def _table(header: list[str], rows: list[list[str]]) -> list[str]:
    return [
        "| " + " | ".join(header) + " |",
        "|" + " --- |" * len(header),
        *("| " + " | ".join(r) + " |" for r in rows),
        "",
    ]


MEASURED = ["ours (mean ± std)", "95% CI", "training seeds × repeats"]


def _wide(table: Table) -> list[str]:
    """Rows x columns, as LaTeX prints it: each cell's text or mean ± std, the paper's beside where it has it."""
    paper = [table.paper_column(j) for j in range(len(table.columns))]
    header = list(table.row_header)
    for column, beside in zip(table.columns, paper, strict=True):
        header += [column.title, "paper"] if beside else [column.title]
    rows = []
    for labels, cells in zip(table.rows, table.cells, strict=True):
        shown = list(labels)
        for cell, column, beside in zip(cells, table.columns, paper, strict=True):
            ours = cell.ours.text(column.digits, column.scale) if cell.ours and cell.ours.repeats else "not run"
            shown.append(cell.text if cell.text is not None else "cited" if cell.ours is None else ours)
            if beside:
                shown.append(cell.paper or "--")
        rows.append(shown)
    return _table(header, rows)


def _long(table: Table) -> list[str]:
    """One line per cell, column by column: ours (mean ± std, the interval, seeds × repeats) and the paper's."""
    several = len(table.columns) > 1
    paper = any(table.paper_column(j) for j in range(len(table.columns)))
    header = [*([table.column_header] if several else []), *table.row_header, *MEASURED, *(["paper"] if paper else [])]
    rows = []
    for j, column in enumerate(table.columns):
        for labels, cells in zip(table.rows, table.cells, strict=True):
            cell = cells[j]
            ours = ["cited, not rerun", "", ""] if cell.ours is None else _cells(cell.ours, column.scale, column.digits)
            beside = [cell.paper or "--"] if paper else []
            rows.append([*([column.title] if several else []), *labels, *ours, *beside])
    return _table(header, rows)


def markdown(table: Table, level: str = "##") -> list[str]:
    """The table as a SUMMARY.md section: its heading, its note, then its cells (none: no section)."""
    if not table.rows:
        return []
    note = [table.note, ""] if table.note else []
    return [f"{level} {table.title}", "", *note, *(_wide(table) if table.wide else _long(table))]


def comparisons(results: Results) -> list[str]:
    """Each comparison the paper makes, per environment where both sides were evaluated: which way it went
    (a - b of the headline metric) and whether the 95% hierarchical bootstrap interval of the gap excludes 0."""
    rows = []
    for (first, second, both), a, b in comparison_pairs():
        for env in PAPER_ENVS:
            ours, scale = results.env(env), SCALE[env]
            gap = difference(*(results.samples(on(ours, side), results.headline(ours)) for side in (a, b)))
            if gap is None:
                continue
            digits = 2 if scale == 1.0 else 1
            went = first if gap.mean > 0 else second if gap.mean < 0 else "neither"
            rows.append([
                f"{first} vs {second} ({both})", f"{env} ({provenance(ours)})", f"{gap.mean * scale:+.{digits}f}",
                f"[{gap.low * scale:+.{digits}f}, {gap.high * scale:+.{digits}f}]", went,
                "yes" if gap.excludes_zero else "no",
            ])  # fmt: skip
    return [
        "## The paper's comparisons",
        "",
        "Each comparison a vs b: the gap a - b of the headline metric (percentage points; Calvin: average length),",
        "its 95% hierarchical bootstrap interval, and whether that interval excludes zero (only then has the",
        "evaluation told the two apart).",
        "",
        *_table(["a vs b", "environment", "a - b", "95% CI", "higher", "interval excludes 0"], rows),
    ]


HELD_OUT_DIGITS = 3


def held_out_comparisons(results: Results) -> list[str]:
    """The paper's comparisons on held-out error: a - b, its 95% interval and whether it excludes 0, per metric
    (action L1; chain EMD where both sides forecast chains) and environment."""
    rows, d = [], HELD_OUT_DIGITS
    for (first, second, both), a, b in comparison_pairs():
        for metric, unit in ((ACTION_L1, "action L1"), (CHAIN_EMD, "chain EMD (px)")):
            for env, ours in PAPER_ENVS.items():
                sides = [results.samples(on(ours, side), metric) for side in (a, b)]
                gap = difference(*sides)
                if gap is None:
                    continue
                lower = second if gap.mean > 0 else first if gap.mean < 0 else "neither"
                # one held-out episode on a side, of one seed: its interval has no spread, so it says nothing
                few = any(sum(map(len, side.values())) < 2 for side in sides)
                excludes = "too few episodes" if few else "yes" if gap.excludes_zero else "no"
                rows.append([
                    f"{first} vs {second} ({both})", f"{env} ({ours})", unit, f"{gap.mean:+.{d}f}",
                    f"[{gap.low:+.{d}f}, {gap.high:+.{d}f}]", lower, excludes,
                ])  # fmt: skip
    return [
        "### The same comparisons on held-out error (offline proxy, lower is better)",
        "",
        "a - b of held-out action L1 (z units) and, where both forecast chains, chain EMD (pixels), with the 95%",
        "hierarchical bootstrap interval over training seeds, then held-out episodes (a side of one episode: too few",
        "to tell). Not the paper's measure.",
        "",
        *_table(["a vs b", "environment", "error", "a - b", "95% CI", "lower", "interval excludes 0"], rows),
    ]


def summary_markdown(results: Results, profile: str, tables: list[Table], companions: list[Table], what: str) -> str:
    """Success first: Table 1 (`tables[0]`), the paper's comparisons on success and on held-out error, the other
    tables; then the held-out companions (`vkt_pipeline.offline`, `what` they are)."""
    lines = [
        f"# Reproduction summary ({profile} profile)",
        "",
        "Every measured number beside the paper's: the mean over training seeds ± the standard deviation over",
        "evaluation repeats, a 95% hierarchical bootstrap interval (training seeds, then their evaluation episodes;",
        '"one seed" where one seed was trained, so it holds no training variance), and the numbers of seeds and',
        f"repeats. {UNITS}",
        "The image-free reference sees joints and the instruction, never an image: a policy no better than it has",
        "not shown that it used vision.",
        "",
        *markdown(tables[0]),
        *comparisons(results),
        *held_out_comparisons(results),
        *(line for table in tables[1:] for line in markdown(table)),
        "## Held-out errors (offline proxy)",
        "",
        f"{what}. Each cell: mean ± std over training seeds, the 95% hierarchical bootstrap interval over training",
        "seeds, then held-out episodes. docs/results.md explains them.",
        "",
        *(line for table in companions for line in markdown(table, "###")),
        "## Which environment stood in for which",
        "",
        STAND_INS,
        "Baselines the paper only cites (GCBC, PerAct, ACT, MCIL) are quoted, not rerun.",
        "",
    ]
    return "\n".join(lines)
