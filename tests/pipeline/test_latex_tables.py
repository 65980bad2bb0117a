"""Every generated table compiles with pdflatex in a minimal article, without an overfull box, whatever names the
params and records carry (underscores, ampersands, percent signs), at the paper profile's widest (17 tasks)."""

from __future__ import annotations

import csv
import shutil
import subprocess
from pathlib import Path

import pytest

from vkt_pipeline import tables
from vkt_pipeline.stages.aggregate import COLUMNS
from vkt_pipeline.stages.report import paper_results

ROOT = Path(__file__).resolve().parents[2]
TASKS = [f"task_{k}-with&odd%name" for k in range(17)]  # as many Meta-World columns as the paper profile has
OBJECTS = ["cup_a", "ball&b", "orange%c"]
DOCUMENT = (
    "\\documentclass{article}\\usepackage{booktabs}\\usepackage{graphicx}\\begin{document}\n%s\n\\end{document}\n"
)


def results(tmp_path: Path) -> tables.Results:
    """Rows for every cell the tables read: each method and agent in each environment, per task and per object."""
    rows = []
    base = dict.fromkeys(COLUMNS, "") | {"chain": "full", "loss": "exact", "data_fraction": 1.0}
    policies = [("vkt", "vkt", a) for a in ("specialized", "general")] + [
        ("bct", "bct", a) for a in ("specialized", "general")
    ]
    policies.append(("image_free", "image_free", "specialized"))
    for method, variant, agent in policies:
        for env in ("calvin", "metaworld", "aloha", "kuka"):
            for run in range(2):
                row = base | {"method": method, "variant": variant, "agent": agent, "env": env, "run": run}
                metric = "average_length" if env == "calvin" else "success_rate"
                rows.append(row | {"metric": metric, "value": 0.25 * (run + 1)})
                names = TASKS if env == "metaworld" else OBJECTS if env == "kuka" else []
                rows += [row | {"metric": "success_rate", "task": name, "value": 0.5} for name in names]
                if env == "calvin":
                    rows += [row | {"metric": f"success_step_{k}", "value": 0.1} for k in range(1, 6)]
    rows.append(base | {"method": "vkt", "variant": "vkt", "agent": "specialized", "env": "metaworld",
                        "targets": "key_frames", "run": 0, "metric": "success_rate", "value": 0.5})  # fmt: skip
    with open(tmp_path / "results.csv", "w", newline="") as f:
        writer = csv.DictWriter(f, COLUMNS)
        writer.writeheader()
        writer.writerows(rows)
    return tables.Results(tmp_path / "results.csv")


def every_table(tmp_path: Path) -> dict[str, str]:
    r, paper = results(tmp_path), paper_results()
    openx = [{"dataset": "kuka_iiwa", "robot": "kuka_iiwa_wsg50", "videos": {"train": 6, "validation": 2},
              "l1_per_sample": {"bct": [0.2, 0.3], "vkt": [0.1, 0.2]}, "relative_precision": 0.6,
              "vkt_better": True}]  # fmt: skip
    return {
        "table1": tables.table_1(r, paper),
        "table_a1": tables.table_a1(r, paper),
        "table_a2": tables.table_a2(r, paper),
        "table_a3": tables.table_a3(r, paper),
        "table_a4": tables.table_a4(r, paper, TASKS),
        "table_a5": tables.table_a5(r, paper),
        "table_forecast_targets": tables.table_forecast_targets(r, "stride"),
        "table_real_robot": tables.table_real_robot(r, paper, OBJECTS),
        "table_openx": tables.table_openx(openx),
    }


def test_names_from_params_and_records_are_escaped():
    assert tables.escape("kuka_iiwa_wsg50 & 5% {x}") == "kuka\\_iiwa\\_wsg50 \\& 5\\% \\{x\\}"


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
