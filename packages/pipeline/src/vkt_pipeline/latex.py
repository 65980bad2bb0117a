"""A `tables.Table` as LaTeX: a booktabs `table` float for `\\input` in a document that loads booktabs and graphicx.

Rows x columns as declared, each measured cell "mean $\\pm$ std" (the std over evaluation repeats), the paper's number
in a column of its own beside ours where the table has it, "--" where the profile did not run that policy. A
tabular wider than the line is scaled down to it, and every name that comes from params or records is escaped.
"""

from __future__ import annotations

from vkt_pipeline.statistics import Summary
from vkt_pipeline.tables import Cell, Table

ONE_SEED = "$^\\dagger$"  # marks a cell whose policy was trained from one seed only
LATEX_SPECIAL = {"\\": r"\textbackslash{}", "&": r"\&", "%": r"\%", "$": r"\$", "#": r"\#", "_": r"\_",
                 "{": r"\{", "}": r"\}", "~": r"\textasciitilde{}", "^": r"\textasciicircum{}"}  # fmt: skip


def escape(text: str) -> str:
    """A name from params or records (task, object, dataset, robot) as LaTeX text."""
    return "".join(LATEX_SPECIAL.get(c, c) for c in str(text))


def summary_cell(summary: Summary, digits: int, scale: float = 1.0) -> str:
    text = summary.latex(digits=digits, scale=scale)
    return text + ONE_SEED if summary.repeats and summary.seeds == 1 else text


def _ours(cell: Cell, digits: int, scale: float) -> str:
    if cell.text is not None:
        return escape(cell.text)
    return "cited" if cell.ours is None else summary_cell(cell.ours, digits, scale)


def booktabs(caption: str, label: str, header: list[str], body: list[list[str]], align: str) -> str:
    """A table float; LaTeX numbers it, so captions carry no number (the paper's own number is named in words).
    A caption whose table marks a cell of one training seed says what the mark means."""
    if any(ONE_SEED in cell for row in body for cell in row):
        caption += f" {ONE_SEED}: one training seed, so the spread holds no training variance."
    lines = [
        "\\begin{table}[t]\\centering",
        f"\\caption{{{caption}}}\\label{{{label}}}",
        "\\resizebox{\\ifdim\\width>\\linewidth\\linewidth\\else\\width\\fi}{!}{%",  # only ever shrinks
        f"\\begin{{tabular}}{{{align}}}\\toprule",
        " & ".join(header) + " \\\\\\midrule",
        *(" & ".join(row) + " \\\\" for row in body),
        "\\bottomrule\n\\end{tabular}}\n\\end{table}\n",
    ]
    return "\n".join(lines)


def render(table: Table) -> str:
    """The table as LaTeX: a row's first label is left blank where it repeats the row above's."""
    paper = [table.paper_column(j) for j in range(len(table.columns))]
    header = [escape(h) for h in table.row_header]
    for column, beside in zip(table.columns, paper, strict=True):
        header += [escape(column.title), "paper"] if beside else [escape(column.title)]
    body = []
    for i, (labels, cells) in enumerate(zip(table.rows, table.cells, strict=True)):
        shown = ["" if k == 0 and i and labels[0] == table.rows[i - 1][0] else escape(t) for k, t in enumerate(labels)]
        for cell, column, beside in zip(cells, table.columns, paper, strict=True):
            shown.append(_ours(cell, column.digits, column.scale))
            if beside:
                shown.append("--" if cell.paper is None else escape(cell.paper))
        body.append(shown)
    align = "l" * len(table.row_header) + "".join("rr" if beside else "r" for beside in paper)
    return booktabs(table.caption, table.label, header, body, align)
