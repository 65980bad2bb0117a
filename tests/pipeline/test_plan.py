"""`vkt plan`: its task counts are the sweep's, its arithmetic the profile's counts over its rates, a time limit
too short for a task's requeues is flagged, and docs/gpu-cluster.md shows what it prints."""

from __future__ import annotations

from pathlib import Path

import pytest

from vkt_pipeline.cluster import ClusterProfile, dvc_stages, load_cluster
from vkt_pipeline.plan import plan, plan_rows, rate, render
from vkt_pipeline.profiles import load_params

ROOT = Path(__file__).resolve().parents[2]


@pytest.mark.parametrize("profile", ["smoke", "default", "paper"])
def test_the_task_counts_are_the_profiles_and_the_gpu_hours_its_steps_over_the_rate(profile):
    params = load_params(ROOT / "experiments" / f"{profile}.yaml")
    rows = {r.stage: r for r in plan_rows(params, dvc_stages(ROOT), load_cluster("example", ROOT))}
    assert rows["pretrain"].tasks == len(params.runs)
    assert rows["fit_head"].tasks == rows["evaluate"].tasks == len(params.policies)
    assert rows["prepare"].tasks == len(params.environments)
    train = params.pretrain_train
    views = {env: len(settings.options.get("cameras", [None])) for env, settings in params.environments.items()}
    samples = sum(
        (run.steps or train.steps) * train.batch_size * sum(views[e] for e in run.envs) / len(run.envs)
        for run in params.runs.values()
    )
    assert rows["pretrain"].work.gpu_h == pytest.approx(samples / rate("train_views_per_gpu_s") / 3600)


def test_a_time_limit_too_short_for_the_requeues_is_flagged():
    params = load_params(ROOT / "experiments" / "paper.yaml")
    raw = {"timeout_min": {"default": 60, "pretrain": 600}, "max_retries": 1}
    short = ClusterProfile.parse(raw, "short.yaml", tuple(dvc_stages(ROOT)))
    (row,) = [r for r in plan_rows(params, dvc_stages(ROOT), short) if r.stage == "pretrain"]
    assert row.legs > row.allowed == 2  # 79 h of Meta-World's 3-view runs in 10 h legs
    flagged = [line for line in render([row], 8).splitlines() if "TOO SHORT" in line]
    assert flagged and flagged[0].startswith("| pretrain |")
    enough = ClusterProfile.parse({**raw, "max_retries": row.legs - 1}, "enough.yaml", tuple(dvc_stages(ROOT)))
    (row,) = [r for r in plan_rows(params, dvc_stages(ROOT), enough) if r.stage == "pretrain"]
    assert "TOO SHORT" not in render([row], 8)


def test_docs_gpu_cluster_shows_the_table_vkt_plan_prints():
    printed = plan("slurm/example.yaml", "paper", root=str(ROOT))
    text = (ROOT / "docs" / "gpu-cluster.md").read_text()
    assert printed in text, (
        "docs/gpu-cluster.md's table is not what `vkt plan --profile paper --cluster slurm/example.yaml` prints: "
        "paste the command's output there"
    )
