"""Every generated table compiles with pdflatex in a minimal article, without an overfull box, whatever names the
params and records carry (underscores, ampersands, percent signs), at the paper profile's widest (17 tasks); and
its LaTeX and its SUMMARY.md Markdown, two renderings of one declaration, hold the same cells."""

from __future__ import annotations

import csv
import shutil
import subprocess
from pathlib import Path

import pytest

from vkt_pipeline import latex, offline, summary, tables
from vkt_pipeline.metrics import ACTION_L1, CHAIN_EMD, chain_emd_step
from vkt_pipeline.results_csv import Results
from vkt_pipeline.stages.aggregate import COLUMNS
from vkt_pipeline.stages.report import paper_results

ROOT = Path(__file__).resolve().parents[2]
TASKS = [f"task_{k}-with&odd%name" for k in range(17)]  # as many Meta-World columns as the paper profile has
OBJECTS = ["cup_a", "ball&b", "orange%c"]
DOCUMENT = (
    "\\documentclass{article}\\usepackage{booktabs}\\usepackage{graphicx}\\begin{document}\n%s\n\\end{document}\n"
)


def results(tmp_path: Path) -> Results:
    """Rows for every cell the tables read: each method and agent in each environment, per task and per object."""
    rows = []
    base = dict.fromkeys(COLUMNS, "") | {"chain": "full", "loss": "exact", "data_fraction": 1.0}
    policies = [("vkt", "vkt", a) for a in ("specialized", "general")] + [
        ("bct", "bct", a) for a in ("specialized", "general")
    ]
    policies.append(("image_free", "image_free", "specialized"))
    for method, variant, agent in policies:
        for env in ("calvin", "metaworld", "aloha", "kuka"):
            for repeat in range(2):
                row = base | {"method": method, "variant": variant, "agent": agent, "env": env, "repeat": repeat}
                metric = "average_length" if env == "calvin" else "success_rate"
                rows.append(row | {"metric": metric, "value": 0.25 * (repeat + 1)})
                names = TASKS if env == "metaworld" else OBJECTS if env == "kuka" else []
                rows += [row | {"metric": "success_rate", "task": name, "value": 0.5} for name in names]
                if env == "calvin":
                    rows += [
                        row | {"metric": f"success_step_{k}", "value": 0.1 * k + 0.01 * repeat} for k in range(1, 6)
                    ]
                held_out = {ACTION_L1: 0.1 + 0.05 * repeat, **({CHAIN_EMD: 2.0 + repeat} if method == "vkt" else {})}
                held_out |= {chain_emd_step(t): 1.0 + t + repeat for t in range(3)} if method == "vkt" else {}
                rows += [row | {"metric": metric, "value": value} for metric, value in held_out.items()]
    rows.append(base | {"method": "vkt", "variant": "vkt", "agent": "specialized", "env": "metaworld",
                        "targets": "key_frames", "repeat": 0, "metric": "success_rate", "value": 0.5})  # fmt: skip
    with open(tmp_path / "results.csv", "w", newline="") as f:
        writer = csv.DictWriter(f, COLUMNS)
        writer.writeheader()
        writer.writerows(rows)
    return Results(tmp_path / "results.csv")


def declared(tmp_path: Path) -> list[tables.Table]:
    """Every table report writes, the success tables and their held-out companions."""
    r = results(tmp_path)
    openx = [{"dataset": "kuka_iiwa", "robot": "kuka_iiwa_wsg50", "videos": {"train": 6, "validation": 2},
              "l1_per_sample": {"scratch": [0.2, 0.3], "vkt": [0.1, 0.2]}, "relative_precision": 0.6,
              "vkt_better": True}]  # fmt: skip
    return [*tables.paper_tables(r, paper_results(), TASKS, OBJECTS, "stride", openx), *offline.companions(r, 3)]


def every_table(tmp_path: Path) -> dict[str, str]:
    return {table.name: latex.render(table) for table in declared(tmp_path)}


def _ours(text: str) -> str:
    """A cell's own number, as either rendering prints it: "mean ± std", "not run" or "cited"."""
    return {"--": "not run", "cited, not rerun": "cited"}.get(text, text.replace(" $\\pm$ ", " ± "))


def latex_cells(tex: str, labels: int) -> dict[tuple, tuple]:
    """(row labels, column title) -> (ours, one training seed, the paper's or "--"), read back from the LaTeX: the
    header pairs a column with "paper" where the paper's numbers stand beside it; a blank first label repeats the
    row above's."""
    header, *body = (line.rstrip(" \\").split(" & ") for line in tex.split("\\toprule\n", 1)[1].split("\\bottomrule")[0]
                     .replace("\\\\\\midrule", "").strip().splitlines())  # fmt: skip
    columns, k = [], labels
    while k < len(header):
        paired = k + 1 < len(header) and header[k + 1] == "paper"
        columns.append((header[k], paired))
        k += 2 if paired else 1
    cells, first = {}, None
    for row in body:
        first = row[0] or first
        key, k = (first, *row[1:labels]), labels
        for title, paired in columns:
            seeds = row[k].endswith(latex.ONE_SEED)
            ours = _ours(row[k].removesuffix(latex.ONE_SEED))
            cells[key, title] = (ours, seeds, row[k + 1] if paired else "--")
            k += 2 if paired else 1
    return cells


def markdown_cells(table: tables.Table) -> dict[tuple, tuple]:
    """The same, read back from the table's SUMMARY.md section, names escaped as LaTeX prints them."""
    lines = [line.strip("| ").split(" | ") for line in summary.markdown(table) if line.startswith("| ")]
    header, body = lines[0], lines[2:]  # the second: the separator
    labels, several = len(table.row_header), len(table.columns) > 1
    cells = {}
    if table.wide:  # rows x columns, as the LaTeX
        columns = [(h, i + 1 < len(header) and header[i + 1] == "paper") for i, h in enumerate(header)
                   if i >= labels and h != "paper"]  # fmt: skip
        for row in body:
            k = labels
            for title, paired in columns:
                key = (tuple(map(latex.escape, row[:labels])), latex.escape(title))
                cells[key] = (_ours(latex.escape(row[k])), None, latex.escape(row[k + 1]) if paired else "--")
                k += 2 if paired else 1
        return cells
    paper = header[-1] == "paper"
    for row in body:
        title, row = (row[0], row[1:]) if several else (table.columns[0].title, row)
        ours, interval = row[labels], row[labels + 1]
        key = (tuple(map(latex.escape, row[:labels])), latex.escape(title))
        cells[key] = (_ours(ours), interval.endswith("(one seed)"), latex.escape(row[-1]) if paper else "--")
    return cells


def test_the_latex_and_the_markdown_of_every_table_hold_the_same_cells(tmp_path):
    for table in declared(tmp_path):
        tex, md = latex_cells(latex.render(table), len(table.row_header)), markdown_cells(table)
        if table.wide:  # SUMMARY's wide tables print no interval, so no one-seed mark: compare the rest
            tex = {key: (ours, None, paper) for key, (ours, _, paper) in tex.items()}
        assert tex == md, table.name
        assert len(tex) == len(table.rows) * len(table.columns), table.name  # every cell, none merged
        measured = [ours for ours, _, _ in tex.values() if ours not in ("not run", "cited")]
        assert measured, f"{table.name}: no measured cell"


def test_each_cell_holds_its_rows_numbers_and_the_papers_beside(tmp_path):
    """The fixture's repeats are 0.25 and 0.5: Table 1's specialized VKT on Meta-World is 37.5 ± 17.7 percent with the
    paper's 55.5 beside it; its Calvin stand-in cell 0.38 ± 0.18 with "--" (the paper's are CALVIN D -> D's)."""
    table_1, *_ = declared(tmp_path)
    cells = latex_cells(latex.render(table_1), 2)
    metaworld = next(c.title for c in table_1.columns if "metaworld" in c.title)
    calvin = next(c.title for c in table_1.columns if "calvin" in c.title)
    assert cells[("specialized", "VKT"), latex.escape(metaworld)] == ("37.5 ± 17.7", True, "55.5")
    assert cells[("specialized", "VKT"), latex.escape(calvin)] == ("0.38 ± 0.18", True, "--")


def test_names_from_params_and_records_are_escaped():
    assert latex.escape("kuka_iiwa_wsg50 & 5% {x}") == "kuka\\_iiwa\\_wsg50 \\& 5\\% \\{x\\}"


def test_captions_carry_no_number_of_their_own(tmp_path):
    """LaTeX numbers the floats: a caption that starts "Table 1:" would print "Table 1: Table 1: ..."."""
    for name, table in every_table(tmp_path).items():
        caption = table.split("\\caption{", 1)[1]
        assert not caption.startswith("Table"), name


@pytest.mark.slow
def test_every_generated_table_compiles_without_an_overfull_box(tmp_path):
    pdflatex = shutil.which("pdflatex")
    assert pdflatex, "pdflatex not found: `make setup` installs Debian's texlive-latex-recommended"
    for name, table in every_table(tmp_path).items():
        (tmp_path / f"{name}.tex").write_text(DOCUMENT % table)
        done = subprocess.run(
            [pdflatex, "-interaction=nonstopmode", "-halt-on-error", f"{name}.tex"],
            cwd=tmp_path, capture_output=True, text=True, timeout=120,
        )  # fmt: skip
        log = (tmp_path / f"{name}.log").read_text(errors="replace")
        assert done.returncode == 0, f"{name}: pdflatex failed:\n{done.stdout[-2000:]}"
        assert "Overfull" not in log, f"{name}: an overfull box:\n{log[log.index('Overfull') :][:500]}"
