"""Stage `aggregate`: every evaluation record -> results/results.csv, one row per (policy, run, metric, task).

Columns say what each policy is (method, variant, general or specialized agent, chain, loss, data fraction,
backbone step), so tables select rows by meaning, not by name. Task "" is the environment's headline metric;
Calvin adds `success_step_k` rows (k = 1..5), Kuka per-object rows.
"""

from __future__ import annotations

import csv
import json
import os
import tempfile

from vkt_pipeline.params import IMAGE_FREE, Params
from vkt_pipeline.workspace import RESULTS_CSV, eval_record

COLUMNS = (
    "policy", "method", "variant", "agent", "chain", "loss", "backbone_step", "data_fraction", "env", "run", "metric",
    "task", "value",
)  # fmt: skip


def policy_columns(params: Params, name: str) -> dict:
    if name in params.image_free_policies:
        columns = dict.fromkeys(COLUMNS, "")
        return columns | {
            "policy": name,
            "method": IMAGE_FREE,
            "variant": IMAGE_FREE,
            "agent": "specialized",
            "data_fraction": 1.0,
            "env": params.image_free_policies[name],
        }
    policy = params.policies[name]
    run = params.runs[policy.backbone]
    return {
        "policy": name,
        "method": "bct" if run.variant == "bct" else "vkt",
        "variant": run.variant,
        "agent": "general" if len(run.envs) > 1 else "specialized",
        "chain": run.chain,
        "loss": run.loss or params.model.get("loss", {}).get("backend", "exact"),
        "backbone_step": policy.backbone_step if policy.backbone_step is not None else "",
        "data_fraction": policy.data_fraction,
        "env": policy.env,
    }


def record_rows(record: dict, columns: dict) -> list[dict]:
    base = {**columns, "run": record["run"]}
    rows = [{**base, "metric": record["metric"], "task": "", "value": record["value"]}]
    for task, value in record.get("per_task", {}).items():
        rows.append({**base, "metric": "success_rate", "task": task, "value": value})
    for k, value in enumerate(record.get("success_rates", []), start=1):
        rows.append({**base, "metric": f"success_step_{k}", "task": "", "value": value})
    for name, fraction in record.get("per_object", {}).items():
        k, n = (int(x) for x in fraction.split("/"))
        rows.append({**base, "metric": "success_rate", "task": name, "value": k / n})
    return rows


def aggregate(params: Params) -> int:
    rows = []
    for name in [*params.policies, *params.image_free_policies]:
        columns = policy_columns(params, name)
        for run in range(params.environments[params.policy_env(name)].eval_runs):
            path = eval_record(name, run)
            if not path.is_file():
                raise FileNotFoundError(f"evaluation record missing: {path} (run `vkt evaluate {name}`)")
            rows.extend(record_rows(json.loads(path.read_text()), columns))
    RESULTS_CSV.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(dir=RESULTS_CSV.parent, prefix=".results.", suffix=".csv")
    with os.fdopen(fd, "w", newline="") as f:
        writer = csv.DictWriter(f, fieldnames=COLUMNS)
        writer.writeheader()
        writer.writerows(rows)
    os.replace(tmp, RESULTS_CSV)
    headline = {}
    for row in rows:
        if row["task"] == "" and not row["metric"].startswith("success_step"):
            headline.setdefault(row["policy"], []).append(float(row["value"]))
    metrics = {policy: {"mean": sum(v) / len(v), "runs": len(v)} for policy, v in headline.items()}
    fd, tmp = tempfile.mkstemp(dir=RESULTS_CSV.parent, prefix=".metrics.", suffix=".json")
    with os.fdopen(fd, "w") as f:
        json.dump(metrics, f, indent=2)
    os.replace(tmp, RESULTS_CSV.parent / "metrics.json")
    return len(rows)
