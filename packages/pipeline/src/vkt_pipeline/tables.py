"""The paper's tables as LaTeX (booktabs), from results/results.csv, each measured number beside the paper's.

Cells are mean +- standard deviation over evaluation runs (results.csv; the intervals of SUMMARY.md resample the
episodes of episodes.csv); "--" where the profile did not run that policy. The
paper's environments map to ours: RLBench -> Meta-World (17 tasks), Calvin -> the Calvin-protocol tabletop,
ALOHA -> gym-aloha, the real Kuka -> the PyBullet Kuka. Baselines the paper only cites are marked as cited.
Each table is a `table` float for `\\input` in a document that loads booktabs and graphicx: a tabular wider than the
line is scaled down to it, and every name that comes from params or records is escaped (`escape`).
"""

from __future__ import annotations

import csv
from collections.abc import Callable
from pathlib import Path

from vkt_pipeline.statistics import Summary, summarize

PAPER_ENVS = {"calvin": "calvin", "rlbench": "metaworld", "aloha": "aloha"}  # the paper's -> our stand-ins
BENCHMARKS = {"calvin": "calvin_d"}  # the paper's benchmark itself, where results hold it (docs/calvin.md)
PAPERS_OWN = {"aloha", "calvin_d"}  # our environments that are the paper's own, not stand-ins
TITLES = {
    "calvin": "Calvin (avg. length)",
    "rlbench": "Meta-World for RLBench (success \\%)",
    "aloha": "ALOHA (success \\%)",
}
SCALE = {"calvin": 1.0, "rlbench": 100.0, "aloha": 100.0}  # our success rates are fractions


def _read(path: Path) -> list[dict]:
    with open(path, newline="") as f:
        return list(csv.DictReader(f))


class Results:
    """results.csv (one row per policy, run, metric and task) and, where the aggregate stage wrote it beside,
    episodes.csv (one row per episode)."""

    def __init__(self, path: Path):
        self.rows = _read(path)
        episodes = Path(path).with_name("episodes.csv")
        self.episode_rows = _read(episodes) if episodes.is_file() else []

    def env(self, paper_env: str) -> str:
        """Our environment in the paper's `paper_env` column: the benchmark itself where these results hold it
        (the real CALVIN, `calvin_d`), else its stand-in."""
        real = BENCHMARKS.get(paper_env)
        return real if real is not None and any(r["env"] == real for r in self.rows) else PAPER_ENVS[paper_env]

    def summary(self, select: Callable[[dict], bool], metric: str, task: str = "") -> Summary:
        """The selected runs' values and, where there are any, their episodes', grouped by training seed
        (`statistics.summarize`: the std over runs, the interval over seeds then episodes)."""
        return summarize(self.values(select, metric, task), self.episodes(select, metric, task))

    def values(self, select: Callable[[dict], bool], metric: str, task: str = "") -> dict[str, list[float]]:
        """Training seed -> the values of the selected runs with that seed."""
        return _grouped(r for r in self.rows if r["metric"] == metric and r["task"] == task and select(r))

    def episodes(self, select: Callable[[dict], bool], metric: str, task: str = "") -> dict[str, list[float]]:
        """Training seed -> the values of the selected episodes under `metric`: those of `task`, or all of them for
        the headline (task ""). Empty where the records have no episodes for it (Calvin's per-step success
        rates, Kuka's per-object ones): their intervals resample runs."""
        chosen = (r for r in self.episode_rows if r["metric"] == metric and task in ("", r["task"]) and select(r))
        return _grouped(chosen)

    def samples(self, select: Callable[[dict], bool], metric: str, task: str = "") -> dict[str, list[float]]:
        """What the intervals resample within each training seed: the episodes where there are any, else runs."""
        return self.episodes(select, metric, task) or self.values(select, metric, task)


def _grouped(rows) -> dict[str, list[float]]:
    groups: dict[str, list[float]] = {}
    for r in rows:
        groups.setdefault(r["train_seed"], []).append(float(r["value"]))
    return groups


def headline(env: str) -> str:
    return "average_length" if env in ("calvin", "calvin_d") else "success_rate"


def provenance(env: str) -> str:
    """Which environment produced a number: `calvin_d, the benchmark` or `calvin, stand-in`."""
    return f"{env}, {'the benchmark' if env in PAPERS_OWN else 'stand-in'}"


def paper_beside(results: Results, paper_env: str, value) -> str:
    """The paper's number, beside ours only where ours comes from the same benchmark or a stand-in with no real
    counterpart here: beside the Calvin stand-in "--", since the paper's Calvin numbers are CALVIN D -> D's."""
    return "--" if paper_env in BENCHMARKS and results.env(paper_env) not in PAPERS_OWN else f"{value}"


def titled(results: Results, paper_env: str) -> str:
    """A column's title with the environment that filled it."""
    return f"{TITLES[paper_env]} ({escape(provenance(results.env(paper_env)))})"


def plain(method: str, agent: str, chain: str = "full", variant: str | None = None, chamfer: bool = False):
    """Rows of the unablated method: the default loss (`chamfer`: the Chamfer ablation's instead) and forecast
    targets, the whole data, the last backbone step."""

    def select(r: dict) -> bool:
        return (
            r["method"] == method
            and r["agent"] == agent
            and r["chain"] == chain
            and r["variant"] == (variant or method)
            and (r["loss"] == "chamfer") == chamfer
            and r["targets"] == ""
            and float(r["data_fraction"]) == 1.0
            and r["backbone_step"] == ""
        )

    return select


def image_free(r: dict) -> bool:
    """Rows of the image-free baseline (joints + instruction, no image): the no-vision reference."""
    return r["method"] == "image_free"


IMAGE_FREE_TITLE = "Image-free (joints + instruction)"


def comparison_pairs() -> list[tuple[tuple[str, str, str], Callable, Callable]]:
    """The comparisons the paper makes: ((a, b, what both are), a's rows, b's rows)."""
    vkt, bct = plain("vkt", "specialized"), plain("bct", "specialized")
    general = {"VKT": plain("vkt", "general"), "BCT": plain("bct", "general")}
    pairs = [  # (a, b, what both are), a's select, b's select
        (("VKT", "BCT", "specialized"), vkt, bct),
        (("VKT", "BCT", "general"), general["VKT"], general["BCT"]),
        (("general", "specialized", "VKT"), general["VKT"], vkt),
        (("general", "specialized", "BCT"), general["BCT"], bct),
        (("full chain", "end effector", "general VKT"), general["VKT"], plain("vkt", "general", chain="end_effector")),
        (("multi-view", "single view", "specialized VKT"), vkt, plain("vkt", "specialized", variant="single_view")),
        (("EMD", "Chamfer", "general VKT"), general["VKT"], plain("vkt", "general", chamfer=True)),
        *(((name, "image-free", "the no-vision reference"), select, image_free) for name, select in
          (("specialized VKT", vkt), ("specialized BCT", bct), ("general VKT", general["VKT"]),
           ("general BCT", general["BCT"]))),
    ]  # fmt: skip
    return pairs


def on(env: str, select):
    return lambda r: r["env"] == env and select(r)


ONE_SEED = "$^\\dagger$"  # marks a cell whose policy was trained from one seed only


def cell(summary: Summary, scale: float) -> str:
    text = summary.latex(digits=2 if scale == 1.0 else 1, scale=scale)
    return text + ONE_SEED if summary.seeds == 1 else text


LATEX_SPECIAL = {"\\": r"\textbackslash{}", "&": r"\&", "%": r"\%", "$": r"\$", "#": r"\#", "_": r"\_",
                 "{": r"\{", "}": r"\}", "~": r"\textasciitilde{}", "^": r"\textasciicircum{}"}  # fmt: skip


def escape(text: str) -> str:
    """A name from params or records (task, object, dataset, robot) as LaTeX text."""
    return "".join(LATEX_SPECIAL.get(c, c) for c in str(text))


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


def table_1(results: Results, paper: dict) -> str:
    body = []
    for agent in ("specialized", "general"):
        for method in ("bct", "vkt"):
            row = [agent.capitalize() if method == "bct" else "", method.upper()]
            for env in ("calvin", "rlbench", "aloha"):
                ours = results.summary(on(results.env(env), plain(method, agent)), headline(results.env(env)))
                row += [cell(ours, SCALE[env]), paper_beside(results, env, paper["table1"][env][method][agent])]
            body.append(row)
    row = ["Reference", IMAGE_FREE_TITLE]
    for env in ("calvin", "rlbench", "aloha"):
        row += [cell(results.summary(on(results.env(env), image_free), headline(results.env(env))), SCALE[env]), "--"]
    body.append(row)
    header = ["Agent", "Method", *(f"{titled(results, e)} & paper" for e in ("calvin", "rlbench", "aloha"))]
    caption = (
        "BCT vs VKT, specialized and general agents (the paper's Table 1; ours: mean $\\pm$ std over runs, the paper's "
        "beside). "
        "The image-free reference sees no image: a policy no better than it has not shown that it used vision."
    )
    return booktabs(caption, "tab:main", header, body, "ll" + "rr" * 3)


def table_a1(results: Results, paper: dict) -> str:
    rows = [("BCT", plain("bct", "general"), "bct"), ("VKT full chain", plain("vkt", "general"), "full")]
    rows.append(("VKT end effector", plain("vkt", "general", chain="end_effector"), "end_effector"))
    body = []
    for title, select, key in rows:
        row = [title]
        for env in ("calvin", "rlbench", "aloha"):
            ours = results.summary(on(results.env(env), select), headline(results.env(env)))
            row += [cell(ours, SCALE[env]), f"{paper['table_a1'][env][key]}"]
        body.append(row)
    header = ["General agent", *(f"{titled(results, e)} & paper" for e in ("calvin", "rlbench", "aloha"))]
    return booktabs(
        "Forecasting the full chain vs the end effector only (the paper's Table A1).",
        "tab:abla-eef",
        header,
        body,
        "l" + "rr" * 3,
    )


def table_a2(results: Results, paper: dict) -> str:
    env = results.env("rlbench")
    single = results.summary(on(env, plain("vkt", "specialized", variant="single_view")), "success_rate")
    multi = results.summary(on(env, plain("vkt", "specialized")), "success_rate")
    body = [
        ["Single view", cell(single, 100), f"{paper['table_a2']['rlbench']['single_view']}"],
        ["Multi view", cell(multi, 100), f"{paper['table_a2']['rlbench']['multi_view']}"],
    ]
    return booktabs(
        "Multi-view vs single-view VKT on RLBench, Meta-World here (the paper's Table A2).",
        "tab:abla-multiview",
        ["Configuration", "ours (\\%)", "paper (\\%)"],
        body,
        "lrr",
    )


def table_forecast_targets(results: Results, profile_targets: str) -> str:
    """Ours, not the paper's: specialized VKT on Meta-World with the profile's forecast targets against each run
    that overrides them (fixed stride vs keyframe to keyframe, the release's choice for RLBench)."""
    env = results.env("rlbench")
    ablations = sorted({r["targets"] for r in results.rows if r["env"] == env and r["targets"]})
    rows = [(f"{escape(profile_targets)} (samples.targets)", plain("vkt", "specialized"))]
    for kind in ablations:
        rows.append((f"{escape(kind)} (the run's targets)", lambda r, kind=kind: _targets_ablation(r, kind)))
    body = [[title, cell(results.summary(on(env, select), "success_rate"), 100)] for title, select in rows]
    caption = (
        "Forecast targets (ours, not in the paper): specialized VKT on Meta-World, the T chains at a fixed stride "
        "or spread from the current step to the next keyframe."
    )
    return booktabs(caption, "tab:abla-targets", ["Forecast targets", "success (\\%)"], body, "lr")


def _targets_ablation(r: dict, kind: str) -> bool:
    return r["method"] == "vkt" and r["agent"] == "specialized" and r["variant"] == "vkt" and r["targets"] == kind


def table_a3(results: Results, paper: dict) -> str:
    body = []
    for env, baseline in (("calvin", "GCBC"), ("rlbench", "PerAct"), ("aloha", "ACT")):
        ours_env = results.env(env)
        general = results.summary(on(ours_env, plain("vkt", "general")), headline(ours_env))
        specialized = results.summary(on(ours_env, plain("vkt", "specialized")), headline(ours_env))
        cited = f"{baseline} {paper['table_a3'][env][baseline]} (cited)"
        body.append([TITLES[env], cited, cell(general, SCALE[env]), cell(specialized, SCALE[env])])
    header = ["Environment", "environment-specific method", "VKT general", "VKT specialized"]
    return booktabs(
        "VKT against environment-specific methods, whose numbers are cited from the paper, not rerun (its Table A3).",
        "tab:baselines",
        header,
        body,
        "llrr",
    )


def table_a4(results: Results, paper: dict, tasks: list[str]) -> str:
    """Per task success on the Meta-World stand-ins, in the order of the paper's RLBench columns."""
    env, body = results.env("rlbench"), []
    for agent in ("specialized", "general"):
        for method in ("bct", "vkt"):
            select = on(env, plain(method, agent))
            cells = [cell(results.summary(select, "success_rate", task), 100) for task in tasks]
            key = f"{method}_{agent}"
            average = f"{cell(results.summary(select, 'success_rate'), 100)} ({paper['table_a4']['average'][key]})"
            body.append([agent, method.upper(), average, *cells])
    select = on(env, image_free)
    cells = [cell(results.summary(select, "success_rate", task), 100) for task in tasks]
    body.append(["reference", IMAGE_FREE_TITLE, cell(results.summary(select, "success_rate"), 100), *cells])
    header = ["Agent", "Method", "Avg. (paper)", *(escape(t.replace("-", " ")) for t in tasks)]
    caption = (
        "Success per task (\\%, the paper's Table A4); the columns are the Meta-World tasks standing in for its "
        "RLBench tasks, in its order."
    )
    return booktabs(caption, "tab:main-rlb", header, body, "llr" + "r" * len(tasks))


def table_a5(results: Results, paper: dict) -> str:
    env, body = results.env("calvin"), []
    for key in ("mcil_specialized", "gcbc_specialized"):
        entry = paper["table_a5"][key]
        name = key.split("_")[0].upper()
        body.append(["specialized", f"{name} (cited)", f"{entry['average_length']}", *(f"{s}" for s in entry["steps"])])
    for agent in ("specialized", "general"):
        for method in ("bct", "vkt"):
            select = on(env, plain(method, agent))
            length = results.summary(select, "average_length")
            steps = [cell(results.summary(select, f"success_step_{k}"), 100) for k in range(1, 6)]
            entry = paper["table_a5"][f"{method}_{agent}"]
            body.append([agent, method.upper(), f"{cell(length, 1.0)} ({entry['average_length']})", *steps])
    select = on(env, image_free)
    steps = [cell(results.summary(select, f"success_step_{k}"), 100) for k in range(1, 6)]
    body.append(["reference", IMAGE_FREE_TITLE, cell(results.summary(select, "average_length"), 1.0), *steps])
    header = ["Agent", "Method", "Avg. length (paper)", "1", "2", "3", "4", "5"]
    return booktabs(
        "Calvin-protocol evaluation sequences: success (\\%) at each of the 5 steps and average length (the paper's "
        "Table A5).",
        "tab:main-calvin",
        header,
        body,
        "llrrrrrr",
    )


def table_real_robot(results: Results, paper: dict, objects: list[str]) -> str:
    body = []
    rows = [("BCT", plain("bct", "specialized"), paper["real_robot"]["bct"])]
    rows += [("VKT", plain("vkt", "specialized"), paper["real_robot"]["vkt"]), (IMAGE_FREE_TITLE, image_free, "--")]
    for title, select, cited in rows:
        select = on("kuka", select)
        cells = [cell(results.summary(select, "success_rate", o), 100) for o in objects]
        body.append([title, f"{cell(results.summary(select, 'success_rate'), 100)} ({cited})", *cells])
    header = ["Method", "Overall (paper)", *map(escape, objects)]
    return booktabs(
        "Real-robot stand-in: Kuka iiwa pick-and-place success (\\%) per object.",
        "tab:real-robot",
        header,
        body,
        "lr" + "r" * len(objects),
    )


def table_openx(records: list[dict]) -> str:
    """Open-X stand-ins: validation action L1 of the whole network fine-tuned from VKT's weights and trained from
    scratch (BCT), and the paper's relative precision |L_vkt - L_bct| / L_vkt (the paper gives it as a figure)."""
    body = []
    for r in records:
        l1 = {m: summarize(r["l1_per_sample"][m]) for m in ("bct", "vkt")}
        interval = {m: f"{s.mean:.4f} [{s.low:.4f}, {s.high:.4f}]" for m, s in l1.items()}
        better = "VKT" if r["vkt_better"] else "BCT"
        videos = f"{r['videos']['train']} / {r['videos']['validation']}"
        body.append(
            [
                f"{escape(r['dataset'])} ({escape(r['robot'])})",
                videos,
                interval["bct"],
                interval["vkt"],
                f"{r['relative_precision']:.3f} ({better} lower)",
            ]
        )
    caption = (
        "Open-X stand-ins: validation action L1 (mean [95\\% bootstrap CI over validation samples]) after full "
        "fine-tuning from VKT weights vs BCT from scratch; relative precision $|L_{vkt} - L_{bct}| / L_{vkt}$. "
        "BCT here is the paper's Open-X BCT: the VKT network and action head, fine-tuned the same way from a random "
        "initialisation (not Table 1's BCT network, \\texttt{variant: bct})."
    )
    header = ["Dataset (robot)", "videos train / val", "BCT (random init) L1", "VKT L1", "relative precision"]
    return booktabs(caption, "tab:openx", header, body, "lcrrr")
