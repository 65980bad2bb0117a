"""The paper's tables, each declared once as data: its rows (what each selects of results.csv, the paper's number
beside it), its columns (environment, metric, task) and the cells they give. `vkt_pipeline.latex` renders a
`Table` as LaTeX (booktabs), `vkt_pipeline.summary` as SUMMARY.md's Markdown; both print the same cells.

Cells are the mean over training seeds +- the standard deviation over evaluation repeats (results.csv), with the
hierarchical bootstrap interval over training seeds, then episodes (episodes.csv; `vkt_pipeline.statistics`).
The paper's environments map to ours: RLBench -> Meta-World (17 tasks), Calvin -> the Calvin-protocol tabletop
(or the real CALVIN, `calvin_d`, where results hold it), ALOHA -> gym-aloha, the real Kuka -> the PyBullet Kuka.
Baselines the paper only cites are rows of their own, marked as cited. The paper's Calvin numbers are CALVIN
D -> D's: they stand beside the real CALVIN's only, "--" beside the stand-in.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass

from vkt_pipeline.results_csv import (
    BENCHMARKS,
    PAPER_ENVS,
    Results,
    image_free,
    on,
    plain,
    targets_ablation,
)
from vkt_pipeline.statistics import Summary, summarize

PAPERS_OWN = {"aloha", "calvin_d"}  # our environments that are the paper's own, not stand-ins
TITLES = {
    "calvin": "Calvin (avg. length)",
    "rlbench": "Meta-World for RLBench (success %)",
    "aloha": "ALOHA (success %)",
}
SCALE = {"calvin": 1.0, "rlbench": 100.0, "aloha": 100.0}  # our success rates are fractions, the paper's percent
IMAGE_FREE_TITLE = "image-free (joints + instruction)"


@dataclass(frozen=True)
class Column:
    title: str  # plain text: the renderers escape it
    scale: float = 1.0  # ours are fractions: 100 prints a success rate in percent
    digits: int = 1


@dataclass(frozen=True)
class Cell:
    ours: Summary | None = None  # None: a number the paper cites, or a text cell
    paper: str | None = None  # the paper's number beside ours ("--": none to set beside it); None: no paper column
    text: str | None = None  # a cell that is not a summary (Open-X's interval, counts)


@dataclass(frozen=True)
class Table:
    name: str  # reports/tables/<name>.tex
    title: str  # SUMMARY's heading
    caption: str  # LaTeX source: LaTeX numbers the float, so no "Table 1:" of its own
    label: str
    row_header: tuple[str, ...]
    rows: tuple[tuple[str, ...], ...]  # each row's labels, plain text
    columns: tuple[Column, ...]
    cells: tuple[tuple[Cell, ...], ...]  # [row][column]
    column_header: str = "environment"  # what the columns are, for SUMMARY's long form
    note: str = ""  # SUMMARY's lines under the heading
    wide: bool = False  # SUMMARY prints it as LaTeX does (rows x columns), not one line per cell

    def paper_column(self, j: int) -> bool:
        """Whether column j has the paper's numbers beside ours."""
        return any(row[j].paper is not None for row in self.cells)


def provenance(env: str) -> str:
    """Which environment produced a number: `calvin_d, the benchmark` or `calvin, stand-in`."""
    return f"{env}, {'the benchmark' if env in PAPERS_OWN else 'stand-in'}"


def paper_beside(results: Results, paper_env: str, value) -> str:
    """The paper's number, beside ours only where ours comes from the same benchmark or a stand-in with no real
    counterpart here: beside the Calvin stand-in "--", since the paper's Calvin numbers are CALVIN D -> D's."""
    return "--" if paper_env in BENCHMARKS and results.env(paper_env) not in PAPERS_OWN else f"{value}"


# --- declaring a table ---------------------------------------------------------------------------------------


@dataclass(frozen=True)
class Row:
    labels: tuple[str, ...]
    select: Callable[[dict], bool] | None  # None: a baseline the paper cites, not ours to run
    paper: Callable[[str], object] | None = None  # a column's key -> the paper's number (None: it gives none)
    env: str | None = None  # the environment of every cell of the row, whatever its columns' (None: theirs)


@dataclass(frozen=True)
class Measure:
    """What a column measures: `metric` of `task` ("" the environment's) on our environment `env`; `key` names
    the column for a row's paper numbers (the paper's environment, a task, a chain step)."""

    column: Column
    env: str
    metric: str
    task: str = ""
    key: str | int = ""


def grid(results: Results, rows: Sequence[Row], measures: Sequence[Measure]) -> tuple[tuple[Cell, ...], ...]:
    """The cells of `rows` x `measures`: ours summarised from results.csv, the paper's beside where a row has it."""

    def cell(row: Row, m: Measure) -> Cell:
        paper = row.paper(m.key) if row.paper is not None else None
        paper = None if paper is None else f"{paper}"
        if row.select is None:
            return Cell(paper=paper)
        return Cell(results.summary(on(row.env or m.env, row.select), m.metric, m.task), paper)

    return tuple(tuple(cell(row, m) for m in measures) for row in rows)


def declare(results: Results, rows: Sequence[Row], measures: Sequence[Measure], **table) -> Table:
    return Table(
        rows=tuple(r.labels for r in rows),
        columns=tuple(m.column for m in measures),
        cells=grid(results, rows, measures),
        **table,
    )


def headline_measure(results: Results, paper_env: str) -> Measure:
    """The paper's `paper_env` column: its headline metric on the environment that fills it, titled with it."""
    env, scale = results.env(paper_env), SCALE[paper_env]
    title = f"{TITLES[paper_env]} ({provenance(env)})"
    return Measure(Column(title, scale, 2 if scale == 1.0 else 1), env, results.headline(env), key=paper_env)


def _success(title: str, env: str, task: str = "", key: str = "") -> Measure:
    return Measure(Column(title, 100.0), env, "success_rate", task, key)


AGENTS = [(agent, method) for agent in ("specialized", "general") for method in ("bct", "vkt")]


def table_1(results: Results, paper: dict) -> Table:
    rows = [
        Row((a, m.upper()), plain(m, a), lambda e, a=a, m=m: paper_beside(results, e, paper["table1"][e][m][a]))
        for a, m in AGENTS
    ]
    rows.append(Row(("reference", IMAGE_FREE_TITLE), image_free, lambda e: "--"))
    caption = (
        "BCT vs VKT, specialized and general agents (the paper's Table 1; ours: mean $\\pm$ std over repeats, the "
        "paper's beside). The image-free reference sees no image: a policy no better than it has not shown that it "
        "used vision."
    )
    return declare(
        results,
        rows,
        [headline_measure(results, e) for e in PAPER_ENVS],
        name="table1",
        title="Table 1: BCT vs VKT",
        caption=caption,
        label="tab:main",
        row_header=("agent", "method"),
    )


def table_a1(results: Results, paper: dict) -> Table:
    def row(title: str, select, key: str) -> Row:
        return Row((title,), select, lambda e: paper_beside(results, e, paper["table_a1"][e][key]))

    rows = [
        row("BCT", plain("bct", "general"), "bct"),
        row("VKT full chain", plain("vkt", "general"), "full"),
        row("VKT end effector", plain("vkt", "general", chain="end_effector"), "end_effector"),
    ]
    return declare(
        results,
        rows,
        [headline_measure(results, e) for e in PAPER_ENVS],
        name="table_a1",
        title="Table A1: full chain vs end effector (general agents)",
        caption="Forecasting the full chain vs the end effector only (the paper's Table A1).",
        label="tab:abla-eef",
        row_header=("general agent",),
    )


def table_a2(results: Results, paper: dict) -> Table:
    cited = paper["table_a2"]["rlbench"]
    rows = [
        Row(("single view",), plain("vkt", "specialized", variant="single_view"), lambda k: cited["single_view"]),
        Row(("multi view",), plain("vkt", "specialized"), lambda k: cited["multi_view"]),
    ]
    env = results.env("rlbench")
    return declare(
        results,
        rows,
        [_success(f"Meta-World for RLBench, success % ({provenance(env)})", env)],
        name="table_a2",
        title="Table A2: single-view vs multi-view VKT (specialized)",
        caption="Multi-view vs single-view VKT on RLBench, Meta-World here (the paper's Table A2).",
        label="tab:abla-multiview",
        row_header=("configuration",),
    )


CITED_BASELINES = {"calvin": "GCBC", "rlbench": "PerAct", "aloha": "ACT"}  # the paper's Table A3


def table_a3(results: Results, paper: dict) -> Table:
    def cited(e: str) -> str:
        baseline = CITED_BASELINES[e]
        return paper_beside(results, e, f"{baseline} {paper['table_a3'][e][baseline]}")

    rows = [Row(("environment-specific method (cited, not rerun)",), None, cited)]
    rows += [
        Row((f"VKT {a}",), plain("vkt", a), lambda e, a=a: paper_beside(results, e, paper["table1"][e]["vkt"][a]))
        for a in ("general", "specialized")
    ]
    caption = (
        "VKT against environment-specific methods (GCBC on Calvin, PerAct on RLBench, ACT on ALOHA), whose numbers "
        "are cited from the paper, not rerun (its Table A3)."
    )
    return declare(
        results,
        rows,
        [headline_measure(results, e) for e in PAPER_ENVS],
        name="table_a3",
        title="Table A3: VKT against environment-specific methods",
        caption=caption,
        label="tab:baselines",
        row_header=("method",),
    )


def _agents_and_reference(paper_of: Callable[[str], Callable[[str], object] | None]) -> list[Row]:
    """Table 1's four agents (`paper_of(f"{method}_{agent}")`: their paper numbers) and the image-free reference."""
    rows = [Row((a, m.upper()), plain(m, a), paper_of(f"{m}_{a}")) for a, m in AGENTS]
    return [*rows, Row(("reference", IMAGE_FREE_TITLE), image_free)]


def table_a4(results: Results, paper: dict, tasks: list[str]) -> Table:
    """Per task success on the Meta-World stand-ins, in the order of the paper's RLBench columns."""
    env = results.env("rlbench")
    average = paper["table_a4"]["average"]
    rows = _agents_and_reference(lambda key: lambda k: average[key] if k == "average" else None)
    measures = [_success("average", env, key="average"), *(_success(t.replace("-", " "), env, t) for t in tasks)]
    caption = (
        "Success per task (\\%, the paper's Table A4, which gives its average beside ours); the columns are the "
        "Meta-World tasks standing in for its RLBench tasks, in its order."
    )
    return declare(
        results,
        rows,
        measures,
        name="table_a4",
        caption=caption,
        label="tab:main-rlb",
        title="Table A4: success per Meta-World task (standing in for the paper's RLBench columns)",
        row_header=("agent", "method"),
        column_header="task",
    )


def table_a5(results: Results, paper: dict) -> Table:
    env = results.env("calvin")
    entries = paper["table_a5"]

    def numbers(key: str):
        entry = entries[key]
        return lambda k: paper_beside(results, "calvin", entry["average_length"] if k == "" else entry["steps"][k - 1])

    cited = [
        Row(("specialized", key.split("_")[0].upper() + " (cited)"), None, numbers(key))
        for key in ("mcil_specialized", "gcbc_specialized")
        if env in PAPERS_OWN  # CALVIN D -> D's numbers: beside the stand-in they would say nothing
    ]
    rows = [*cited, *_agents_and_reference(numbers)]
    measures = [Measure(Column(f"average length ({provenance(env)})", 1.0, 2), env, "average_length", key="")]
    measures += [
        Measure(Column(f"success at step {k} (%)", 100.0), env, f"success_step_{k}", key=k) for k in range(1, 6)
    ]
    caption = (
        "Calvin-protocol evaluation sequences: success (\\%) at each of the 5 steps and average length (the paper's "
        "Table A5)."
    )
    return declare(
        results,
        rows,
        measures,
        name="table_a5",
        title="Table A5: Calvin-protocol evaluation sequences",
        caption=caption,
        label="tab:main-calvin",
        row_header=("agent", "method"),
        column_header="metric",
    )


def table_real_robot(results: Results, paper: dict, objects: list[str]) -> Table:
    cited = paper["real_robot"]
    rows = [
        Row((m.upper(),), plain(m, "specialized"), lambda k, m=m: cited[m] if k == "overall" else None)
        for m in ("bct", "vkt")
    ]
    rows.append(Row((IMAGE_FREE_TITLE,), image_free))
    measures = [_success("overall", "kuka", key="overall"), *(_success(o, "kuka", o) for o in objects)]
    return declare(
        results,
        rows,
        measures,
        name="table_real_robot",
        title="Real robot: Kuka pick-and-place (PyBullet stand-in)",
        caption="Real-robot stand-in: Kuka iiwa pick-and-place success (\\%) per object.",
        label="tab:real-robot",
        row_header=("method",),
        column_header="object",
    )


def table_forecast_targets(results: Results, profile_targets: str) -> Table:
    """Ours, not the paper's: specialized VKT on Meta-World with the profile's forecast targets against each run
    that overrides them (fixed stride vs keyframe to keyframe, the release's choice for RLBench)."""
    env = results.env("rlbench")
    kinds = sorted({r["targets"] for r in results.rows if r["env"] == env and r["targets"]})
    rows = [Row((f"{profile_targets} (samples.targets)",), plain("vkt", "specialized"))]
    rows += [Row((f"{kind} (the run's targets)",), targets_ablation(kind)) for kind in kinds]
    caption = (
        "Forecast targets (ours, not in the paper): specialized VKT on Meta-World, the T chains at a fixed stride "
        "or spread from the current step to the next keyframe."
    )
    return declare(
        results,
        rows,
        [_success(f"success % ({provenance(env)})", env)],
        name="table_forecast_targets",
        title="Forecast targets (ours, not in the paper): specialized VKT on Meta-World",
        caption=caption,
        label="tab:abla-targets",
        row_header=("forecast targets",),
    )


def table_openx(records: list[dict]) -> Table:
    """Open-X stand-ins: validation action L1 of the whole network fine-tuned from VKT's weights and trained from
    scratch (the paper's Open-X "BCT"), and the paper's relative precision (it gives it as a figure)."""
    rows, cells = [], []
    for r in records:
        l1 = {m: summarize(r["l1_per_sample"][m]) for m in ("scratch", "vkt")}
        interval = [Cell(text=f"{s.mean:.4f} [{s.low:.4f}, {s.high:.4f}]") for s in (l1["scratch"], l1["vkt"])]
        better = "VKT" if r["vkt_better"] else "from scratch"
        rows.append((f"{r['dataset']} ({r['robot']})", f"{r['videos']['train']} / {r['videos']['validation']}"))
        cells.append((*interval, Cell(text=f"{r['relative_precision']:.3f} ({better} lower)")))
    caption = (
        "Open-X stand-ins: validation action L1 (mean [95\\% bootstrap CI over validation samples]) after full "
        "fine-tuning from VKT weights vs from scratch; relative precision $|L_{vkt} - L_{scratch}| / L_{vkt}$. "
        "From scratch is what the paper calls BCT on Open-X: the VKT network and action head, fine-tuned the same way "
        "from a random initialisation (not Table 1's BCT network, \\texttt{variant: bct})."
    )
    note = (
        "Validation action L1, mean and 95% bootstrap CI over validation samples (one training seed); relative\n"
        "precision |L_vkt - L_scratch| / L_vkt as the paper defines it (the paper shows it as a figure, no numbers).\n"
        "From scratch is what the paper calls BCT on Open-X: the VKT network and action head, fine-tuned the same way\n"
        "from a random initialisation (not Table 1's BCT network, `variant: bct`)."
    )
    columns = tuple(Column(t) for t in ("from scratch L1", "VKT L1", "relative precision"))
    return Table(
        "table_openx",
        "Open-X: full fine-tuning from VKT weights vs from scratch",
        caption,
        "tab:openx",
        ("dataset (robot)", "videos train / val"),
        tuple(rows),
        columns,
        tuple(cells),
        note=note,
        wide=True,
    )


def paper_tables(
    results: Results, paper: dict, tasks: list[str], objects: list[str], targets: str, openx: list[dict]
) -> list[Table]:
    """Every success table, in SUMMARY's order (Open-X's only where the profile runs it)."""
    tables = [
        table_1(results, paper),
        table_a1(results, paper),
        table_a2(results, paper),
        table_a3(results, paper),
        table_a4(results, paper, tasks),
        table_a5(results, paper),
        table_forecast_targets(results, targets),
        table_real_robot(results, paper, objects),
    ]
    return [*tables, table_openx(openx)]
