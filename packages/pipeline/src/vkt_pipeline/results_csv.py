"""results/results.csv and episodes.csv read back (`Results`), and what selects their rows by meaning: the
unablated method (`plain`), the image-free reference, a forecast-target ablation, an environment, and the pairs of
row selections the paper compares (`comparison_pairs`). The tables (`vkt_pipeline.tables`), SUMMARY's comparisons
and the figures read results through these.
"""

from __future__ import annotations

import csv
from collections.abc import Callable
from pathlib import Path

from vkt_pipeline.metrics import HELD_OUT
from vkt_pipeline.statistics import Summary, summarize

PAPER_ENVS = {"calvin": "calvin", "rlbench": "metaworld", "aloha": "aloha"}  # the paper's -> our stand-ins
BENCHMARKS = {"calvin": "calvin_d"}  # the paper's benchmark itself, where results hold it (docs/calvin.md)
NOT_HEADLINES = ("success_step_", HELD_OUT)  # environment rows (task "") that are not a record's headline


def _read(path: Path) -> list[dict]:
    with open(path, newline="") as f:
        return list(csv.DictReader(f))


class Results:
    """results.csv (one row per policy, repeat, metric and task) and, where the aggregate stage wrote it beside,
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

    def headline(self, env: str) -> str:
        """The headline metric `env`'s evaluation records name (Calvin's average length, a success rate), as
        results.csv holds it; an environment nothing evaluated has none, and its cells are empty whatever they
        select, so any name serves: the success rate."""
        named = {r["metric"] for r in self.rows if r["env"] == env and r["task"] == ""}
        named = {m for m in named if not m.startswith(NOT_HEADLINES)}
        if len(named) > 1:
            raise ValueError(f"results.csv: environment {env!r} has more than one headline metric: {sorted(named)}")
        return named.pop() if named else "success_rate"

    def summary(self, select: Callable[[dict], bool], metric: str, task: str = "") -> Summary:
        """The selected repeats' values and, where there are any, their episodes', grouped by training seed
        (`statistics.summarize`: the std over repeats, the interval over seeds then episodes)."""
        return summarize(self.values(select, metric, task), self.episodes(select, metric, task))

    def values(self, select: Callable[[dict], bool], metric: str, task: str = "") -> dict[str, list[float]]:
        """Training seed -> the values of the selected repeats with that seed."""
        return _grouped(r for r in self.rows if r["metric"] == metric and r["task"] == task and select(r))

    def episodes(self, select: Callable[[dict], bool], metric: str, task: str = "") -> dict[str, list[float]]:
        """Training seed -> the values of the selected episodes under `metric`: those of `task`, or all of them for
        the headline (task ""). Empty where the records have no episodes for it (Calvin's per-step success
        rates, Kuka's per-object ones): their intervals resample repeats."""
        chosen = (r for r in self.episode_rows if r["metric"] == metric and task in ("", r["task"]) and select(r))
        return _grouped(chosen)

    def samples(self, select: Callable[[dict], bool], metric: str, task: str = "") -> dict[str, list[float]]:
        """What the intervals resample within each training seed: the episodes where there are any, else repeats."""
        return self.episodes(select, metric, task) or self.values(select, metric, task)


def _grouped(rows) -> dict[str, list[float]]:
    groups: dict[str, list[float]] = {}
    for r in rows:
        groups.setdefault(r["train_seed"], []).append(float(r["value"]))
    return groups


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


def targets_ablation(kind: str) -> Callable[[dict], bool]:
    """Rows of specialized VKT trained on forecast targets `kind` (a run's override of samples.targets)."""
    return lambda r: (
        r["method"] == "vkt" and r["variant"] == "vkt" and r["agent"] == "specialized" and r["targets"] == kind
    )


def on(env: str, select):
    return lambda r: r["env"] == env and select(r)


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
        *(
            ((name, "image-free", "the no-vision reference"), select, image_free)
            for name, select in (
                ("specialized VKT", vkt),
                ("specialized BCT", bct),
                ("general VKT", general["VKT"]),
                ("general BCT", general["BCT"]),
            )
        ),
    ]
    return pairs
