"""reports/SUMMARY.md: every number the tables hold, beside the paper's, with its spread and a bootstrap interval.

Each measured cell is the mean over training seeds ± the standard deviation over evaluation runs, with a 95%
hierarchical bootstrap interval (training seeds, then their evaluation episodes: `vkt_pipeline.statistics`; "one
seed" where one seed was trained, so the interval holds no training variance) and the number of seeds and runs;
Open-X L1s are over validation samples instead. The image-free reference (joints and instruction, no image)
stands beside every success rate.
"""

from __future__ import annotations

from vkt_pipeline.offline import held_out_comparisons, summary_sections
from vkt_pipeline.statistics import Summary, difference, summarize
from vkt_pipeline.tables import (
    SCALE,
    Results,
    comparison_pairs,
    headline,
    image_free,
    on,
    paper_beside,
    plain,
    provenance,
)

STAND_INS = """| paper | here |
| --- | --- |
| Calvin D (PyBullet, Panda) | the Calvin-protocol PyBullet tabletop (`vkt_envs.calvin`), 5-task evaluation sequences |
| RLBench, 17 tasks, 3 views | Meta-World v3, 17 tasks mirroring the paper's (`vkt_envs.metaworld`), 3 cameras |
| ALOHA sim cube transfer | gym-aloha `AlohaTransferCube-v0` (`vkt_envs.aloha`) |
| real Kuka iiwa pick-and-place | PyBullet Kuka iiwa + WSG50, 9 objects, 2 boxes (`vkt_envs.kuka`) |
| Open-X, 4 datasets, hand-annotated keypoints | our 4 robots' recordings, one view, joint frames as 2D keypoints |
"""
UNITS = "Success rates in percent; Calvin in average length (consecutive subtasks solved, of 5)."


def _cells(s: Summary, scale: float) -> list[str]:
    if s.runs == 0:
        return ["not run", "", "0"]
    digits = 2 if scale == 1.0 else 1
    interval = f"[{s.low * scale:.{digits}f}, {s.high * scale:.{digits}f}]"
    return [
        s.text(digits, scale),
        interval + (" (one seed)" if s.seeds == 1 else ""),
        f"{s.seeds} × {s.runs // s.seeds}" if s.runs % s.seeds == 0 else f"{s.seeds} seeds, {s.runs} runs",
    ]


def _table(header: list[str], rows: list[list[str]]) -> list[str]:
    return [
        "| " + " | ".join(header) + " |",
        "|" + " --- |" * len(header),
        *("| " + " | ".join(r) + " |" for r in rows),
        "",
    ]


MEASURED = ["ours (mean ± std)", "95% CI", "training seeds × runs"]


def _env_name(results: Results, env: str) -> str:
    return f"{env} ({provenance(results.env(env))})"


def table_1(results: Results, paper: dict) -> list[str]:
    rows = []
    for env in ("calvin", "rlbench", "aloha"):
        ours, metric, scale = results.env(env), headline(results.env(env)), SCALE[env]
        for agent in ("specialized", "general"):
            for method in ("bct", "vkt"):
                s = results.summary(on(ours, plain(method, agent)), metric)
                rows.append(
                    [
                        _env_name(results, env),
                        agent,
                        method.upper(),
                        *_cells(s, scale),
                        paper_beside(results, env, paper["table1"][env][method][agent]),
                    ]
                )
        rows.append(
            [
                _env_name(results, env),
                "reference",
                "image-free",
                *_cells(results.summary(on(ours, image_free), metric), scale),
                "--",
            ]
        )
    return ["## Table 1: BCT vs VKT", "", *_table(["environment", "agent", "method", *MEASURED, "paper"], rows)]


def table_a1(results: Results, paper: dict) -> list[str]:
    rows = []
    for env in ("calvin", "rlbench", "aloha"):
        ours, metric, scale = results.env(env), headline(results.env(env)), SCALE[env]
        for title, select, key in (
            ("BCT", plain("bct", "general"), "bct"),
            ("VKT full chain", plain("vkt", "general"), "full"),
            ("VKT end effector", plain("vkt", "general", chain="end_effector"), "end_effector"),
        ):
            rows.append(
                [
                    _env_name(results, env),
                    title,
                    *_cells(results.summary(on(ours, select), metric), scale),
                    str(paper["table_a1"][env][key]),
                ]
            )
    return [
        "## Table A1: full chain vs end effector (general agents)",
        "",
        *_table(["environment", "chain", *MEASURED, "paper"], rows),
    ]


def table_a2(results: Results, paper: dict) -> list[str]:
    ours = results.env("rlbench")
    rows = [
        [
            title,
            *_cells(results.summary(on(ours, plain("vkt", "specialized", variant=v)), "success_rate"), 100),
            str(paper["table_a2"]["rlbench"][key]),
        ]
        for title, v, key in (("single view", "single_view", "single_view"), ("multi view", None, "multi_view"))
    ]
    return [
        "## Table A2: single-view vs multi-view VKT (specialized, Meta-World for RLBench)",
        "",
        *_table(["configuration", *MEASURED, "paper"], rows),
    ]


def table_a3(results: Results, paper: dict) -> list[str]:
    rows = []
    for env, baseline in (("calvin", "GCBC"), ("rlbench", "PerAct"), ("aloha", "ACT")):
        ours, metric, scale = results.env(env), headline(results.env(env)), SCALE[env]
        for agent in ("general", "specialized"):
            s = results.summary(on(ours, plain("vkt", agent)), metric)
            rows.append(
                [
                    _env_name(results, env),
                    f"VKT {agent}",
                    *_cells(s, scale),
                    f"{baseline} {paper['table_a3'][env][baseline]} (cited, not rerun)",
                ]
            )
    return [
        "## Table A3: VKT against environment-specific methods",
        "",
        *_table(["environment", "agent", *MEASURED, "paper's baseline"], rows),
    ]


def table_a4(results: Results, paper: dict, tasks: list[str]) -> list[str]:
    ours = results.env("rlbench")
    agents = [(f"{m.upper()} {a}", plain(m, a), f"{m}_{a}") for a in ("specialized", "general") for m in ("bct", "vkt")]
    rows = []
    for title, select, key in [*agents, ("image-free", image_free, None)]:
        for task in ["", *tasks]:
            cited = str(paper["table_a4"]["average"][key]) if key and not task else "--"
            rows.append(
                [task or "average", title, *_cells(results.summary(on(ours, select), "success_rate", task), 100), cited]
            )
    return [
        "## Table A4: success per Meta-World task (standing in for the paper's RLBench columns)",
        "",
        *_table(["task", "method", *MEASURED, "paper (average only)"], rows),
    ]


def table_a5(results: Results, paper: dict) -> list[str]:
    ours = results.env("calvin")
    agents = [(f"{m.upper()} {a}", plain(m, a), f"{m}_{a}") for a in ("specialized", "general") for m in ("bct", "vkt")]
    rows = []
    for title, select, key in [*agents, ("image-free", image_free, None)]:
        entry = paper["table_a5"][key] if key else None
        s = results.summary(on(ours, select), "average_length")
        rows.append([title, "average length", *_cells(s, 1.0), str(entry["average_length"]) if entry else "--"])
        for k in range(1, 6):
            s = results.summary(on(ours, select), f"success_step_{k}")
            rows.append([title, f"success at step {k}", *_cells(s, 100), str(entry["steps"][k - 1]) if entry else "--"])
    title = "## Table A5: Calvin-protocol evaluation sequences"
    return [title, "", *_table(["method", "metric", *MEASURED, "paper"], rows)]


def table_real_robot(results: Results, paper: dict, objects: list[str]) -> list[str]:
    rows = []
    for title, select, cited in (
        ("BCT", plain("bct", "specialized"), paper["real_robot"]["bct"]),
        ("VKT", plain("vkt", "specialized"), paper["real_robot"]["vkt"]),
        ("image-free", image_free, "--"),
    ):
        for task in ["", *objects]:
            s = results.summary(on("kuka", select), "success_rate", task)
            rows.append([title, task or "overall", *_cells(s, 100), str(cited) if not task else "--"])
    return [
        "## Real robot: Kuka pick-and-place (PyBullet stand-in)",
        "",
        *_table(["method", "object", *MEASURED, "paper"], rows),
    ]


def openx(records: list[dict]) -> list[str]:
    if not records:
        return []
    rows = []
    for r in records:
        bct, vkt = (summarize(r["l1_per_sample"][m]) for m in ("bct", "vkt"))
        better = "VKT" if r["vkt_better"] else "BCT"
        videos = f"{r['videos']['train']} / {r['videos']['validation']}"
        l1 = [f"{s.mean:.4f} [{s.low:.4f}, {s.high:.4f}]" for s in (bct, vkt)]
        rows.append([f"{r['dataset']} ({r['robot']})", videos, *l1, f"{r['relative_precision']:.3f} ({better} lower)"])
    return [
        "## Open-X: full fine-tuning from VKT weights vs BCT from scratch",
        "",
        "Validation action L1, mean and 95% bootstrap CI over validation samples (one training seed); relative",
        "precision |L_vkt - L_bct| / L_vkt as the paper defines it (the paper shows it as a figure, no numbers).",
        "BCT here is the paper's Open-X BCT: the VKT network and action head, fine-tuned the same way from a random",
        "initialisation (not Table 1's BCT network, `variant: bct`).",
        "",
        *_table(
            ["dataset (robot)", "videos train / val", "BCT (random init) L1", "VKT L1", "relative precision"], rows
        ),
    ]


def comparisons(results: Results) -> list[str]:
    """Each comparison the paper makes, per environment where both sides were evaluated: which way it went
    (a - b of the headline metric) and whether the 95% hierarchical bootstrap interval of the gap excludes 0."""
    rows = []
    for (first, second, both), a, b in comparison_pairs():
        for env in ("calvin", "rlbench", "aloha"):
            ours, scale = results.env(env), SCALE[env]
            gap = difference(*(results.samples(on(ours, side), headline(ours)) for side in (a, b)))
            if gap is None:
                continue
            digits = 2 if scale == 1.0 else 1
            went = first if gap.mean > 0 else second if gap.mean < 0 else "neither"
            rows.append([
                f"{first} vs {second} ({both})", _env_name(results, env), f"{gap.mean * scale:+.{digits}f}",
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


def summary_markdown(
    results: Results,
    paper: dict,
    profile: str,
    tasks: list[str],
    objects: list[str],
    openx_records: list[dict],
    horizon: int,
) -> str:
    """Success first (the headline), each table's held-out companion after them (`vkt_pipeline.offline`); T =
    `horizon` forecast steps."""
    lines = [
        f"# Reproduction summary ({profile} profile)",
        "",
        "Every measured number beside the paper's: the mean over training seeds ± the standard deviation over",
        "evaluation runs, a 95% hierarchical bootstrap interval (training seeds, then their evaluation episodes;",
        '"one seed" where one seed was trained, so it holds no training variance), and the numbers of seeds and',
        f"runs. {UNITS}",
        "The image-free reference sees joints and the instruction, never an image: a policy no better than it has",
        "not shown that it used vision.",
        "",
        *table_1(results, paper),
        *comparisons(results),
        *held_out_comparisons(results),
        *table_a1(results, paper),
        *table_a2(results, paper),
        *table_a3(results, paper),
        *table_a4(results, paper, tasks),
        *table_a5(results, paper),
        *table_real_robot(results, paper, objects),
        *openx(openx_records),
        *summary_sections(results, horizon),
        "## Which environment stood in for which",
        "",
        STAND_INS,
        "Baselines the paper only cites (GCBC, PerAct, ACT, MCIL) are quoted, not rerun.",
        "",
    ]
    return "\n".join(lines)
