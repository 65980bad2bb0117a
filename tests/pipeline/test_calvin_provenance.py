"""Which environment filled the paper's Calvin column: the stand-in (`calvin`) unless the results hold the real
CALVIN (`calvin_d`, experiments/paper-calvin.yaml); every Table 1 column and SUMMARY row says which, and the
paper's Calvin numbers (CALVIN D -> D) stand beside the real benchmark's only."""

from __future__ import annotations

import csv
from pathlib import Path

import pytest

from vkt_pipeline import latex, summary, tables
from vkt_pipeline.results_csv import Results
from vkt_pipeline.stages.aggregate import COLUMNS
from vkt_pipeline.stages.report import paper_results


def results(tmp_path: Path, calvin: str) -> Results:
    base = dict.fromkeys(COLUMNS, "") | {"chain": "full", "loss": "exact", "data_fraction": 1.0, "repeat": 0}
    rows = []
    for method in ("vkt", "bct"):
        for agent in ("specialized", "general"):
            for env, metric in ((calvin, "average_length"), ("metaworld", "success_rate"), ("aloha", "success_rate")):
                policy = {"method": method, "variant": method, "agent": agent, "env": env}
                rows.append(base | policy | {"metric": metric, "value": 0.5})
    with open(tmp_path / "results.csv", "w", newline="") as f:
        writer = csv.DictWriter(f, COLUMNS)
        writer.writeheader()
        writer.writerows(rows)
    return Results(tmp_path / "results.csv")


CASES = [("calvin", "calvin, stand-in", False), ("calvin_d", "calvin_d, the benchmark", True)]


@pytest.mark.parametrize(("calvin", "label", "paper_shown"), CASES)
def test_the_calvin_column_names_its_environment_and_the_paper_stands_beside_calvin_only(
    tmp_path, calvin, label, paper_shown
):
    r, paper = results(tmp_path, calvin), paper_results()
    assert r.env("calvin") == calvin and r.env("rlbench") == "metaworld"
    table = tables.table_1(r, paper)
    text = latex.render(table)
    assert latex.escape(label) in text and latex.escape("metaworld, stand-in") in text
    lines = summary.markdown(table)
    rows = [line for line in lines if line.startswith(f"| Calvin (avg. length) ({label}) | specialized | VKT")]
    assert len(rows) == 1 and "0.50" in rows[0]
    assert rows[0].endswith(f"| {paper['table1']['calvin']['vkt']['specialized']} |" if paper_shown else "| -- |")
    aloha = [line for line in lines if line.startswith("| ALOHA (success %) (aloha, the benchmark) |")]
    assert aloha and not any(line.endswith("| -- |") for line in aloha[:4])
    a5 = latex.render(tables.table_a5(r, paper))  # the cited CALVIN baselines beside the benchmark only
    assert ("GCBC (cited)" in a5) == paper_shown
