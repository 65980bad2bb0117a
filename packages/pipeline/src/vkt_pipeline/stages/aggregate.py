"""Stage `aggregate`: every evaluation record -> results/results.csv, one row per (policy, repeat, metric, task), and
results/episodes.csv, one row per evaluated episode (the same columns; value: its success, 0 or 1, or a Calvin
sequence's completed length; task: the episode's own), from which the tables' intervals resample.

Columns say what each policy is (method, variant, general or specialized agent, chain, loss, forecast targets,
data fraction, backbone step), so tables select rows by meaning, not by name. `targets` is the run's override of
samples.targets (the forecast-target ablation), "" where it forecasts what samples.targets sets for the env;
`backbone_step` "" is the last one; `train_seed` the seed the policy trained with (policies that differ in it
alone are replicates of one cell). Task "" is the environment's headline metric;
Calvin adds `success_step_k` rows (k = 1..5), Kuka per-object rows.

Beside them, the held-out errors (results/eval/<policy>/held_out.json, `vkt_pipeline.held_out`): per replicate
(`repeat`: its index among the training seeds) `held_out_action_l1` and, for VKT, `held_out_chain_emd` (the mean over
forecast steps) and `held_out_chain_emd_step_t` (t = 0..T-1), each for the environment (task "", the mean over its
held-out episodes) and per task; episodes.csv holds every held-out episode's, the unit the intervals resample.

`loss` is what the backbone trained with: "l1 (actions)" for BCT, which regresses actions and has no point loss,
else the chain loss backend ("exact", "sinkhorn", "pot", "chamfer"), read from the pretraining record (the model
config in its checkpoint's checkpoint.json) and, where no checkpoint is on disk, resolved from params as
`pretrain` resolves it.
"""

from __future__ import annotations

import csv
from pathlib import Path

from vkt_core.atomic_files import atomic_write
from vkt_core.evaluation import EvaluationRecord
from vkt_core.records import read_record, write_record
from vkt_pipeline.entries import PolicyParams
from vkt_pipeline.metrics import ACTION_L1, CHAIN_EMD, HELD_OUT, chain_emd_step
from vkt_pipeline.params import IMAGE_FREE, Params
from vkt_pipeline.workspace import EPISODES_CSV, RESULTS_CSV, eval_record, held_out_record, pretrain_dir

COLUMNS = (
    "policy", "method", "variant", "agent", "chain", "loss", "targets", "backbone_step", "data_fraction", "train_seed",
    "env", "repeat", "metric", "task", "value",
)  # fmt: skip
BCT_LOSS = "l1 (actions)"  # BCT's objective: L1 on its (normalised) actions; it predicts no chains


def backbone_loss(params: Params, policy: PolicyParams) -> str:
    """The loss the policy's backbone trained with: BCT's L1 on actions, else the chain loss backend. Read from the
    model config its pretraining record holds (checkpoint.json of the checkpoint the policy uses: its
    `backbone_step`, else the last); without one on disk, params': the run's `loss`, else model.loss.backend."""
    model = _pretrained_model(pretrain_dir(policy.backbone), policy.backbone_step)
    if model is not None:
        variant, backend = model["variant"], model["loss"]["backend"]
    else:
        run = params.runs[policy.backbone]
        variant, backend = run.variant, run.loss or params.model.loss.backend
    return BCT_LOSS if variant == "bct" else str(backend)


def _pretrained_model(run: Path, step: int | None) -> dict | None:
    """The model config in the checkpoint.json of checkpoint `step` of pretraining run `run` (None: of its last
    checkpoint), or None when there is no such checkpoint."""
    from vkt_train.checkpoint import latest_checkpoint

    checkpoint = latest_checkpoint(run) if step is None else run / "checkpoints" / f"step_{step:06d}"
    if checkpoint is None or not (checkpoint / "checkpoint.json").is_file():
        return None
    return read_record(checkpoint / "checkpoint.json")["config"]["model"]


def policy_columns(params: Params, name: str) -> dict:
    if name in params.image_free_policies:
        columns = dict.fromkeys(COLUMNS, "")
        return columns | {
            "policy": name,
            "method": IMAGE_FREE,
            "variant": IMAGE_FREE,
            "agent": "specialized",
            "data_fraction": 1.0,
            "train_seed": params.image_free_seeds[0],  # each record names its replicate's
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
        "loss": backbone_loss(params, policy),
        "targets": run.targets or "",
        "backbone_step": policy.backbone_step if policy.backbone_step is not None else "",
        "data_fraction": policy.data_fraction,
        "train_seed": params.training_seed(policy.backbone),
        "env": policy.env,
    }


def record_rows(record: dict, columns: dict) -> list[dict]:
    """results.csv rows of an evaluation record file (`EvaluationRecord`'s fields and the repeat it is)."""
    base = {**columns, "repeat": record["repeat"]}
    return [{**base, "metric": m, "task": t, "value": v} for m, t, v in EvaluationRecord.from_json(record).rows()]


def episode_rows(record: dict, columns: dict) -> list[dict]:
    """One row per episode of the record under its headline metric: a Calvin sequence's length, else a success."""
    evaluation = EvaluationRecord.from_json(record)
    base = {**columns, "repeat": record["repeat"], "metric": evaluation.metric}
    return [{**base, "task": task, "value": value} for task, value in evaluation.episode_values()]


def held_out_values(episode: dict) -> dict[str, float]:
    """metric -> value of one held-out episode: its action L1 and, for VKT, its chain EMD (the mean over forecast
    steps, and each step's); a step no view saw (null) is left out."""
    values = {ACTION_L1: episode["action_l1"]}
    if "chain_emd" in episode:
        steps = [v for v in episode["chain_emd"] if v is not None]
        values |= {CHAIN_EMD: sum(steps) / len(steps)} if steps else {}
        values |= {chain_emd_step(t): v for t, v in enumerate(episode["chain_emd"]) if v is not None}
    return values


def held_out_rows(record: dict, columns: dict) -> tuple[list[dict], list[dict]]:
    """results.csv rows (per replicate: the environment's mean and each task's) and episodes.csv rows of a policy's
    held-out errors (results/eval/<policy>/held_out.json)."""
    rows, episodes = [], []
    for index, replicate in enumerate(record["replicates"]):
        base = {**columns, "train_seed": replicate["train_seed"], "repeat": index}
        per_task: dict[tuple[str, str], list[float]] = {}
        for episode in replicate["episodes"]:
            for metric, value in held_out_values(episode).items():
                episodes.append({**base, "metric": metric, "task": episode["task"], "value": value})
                per_task.setdefault((metric, ""), []).append(value)
                per_task.setdefault((metric, episode["task"]), []).append(value)
        for (metric, task), values in per_task.items():
            rows.append({**base, "metric": metric, "task": task, "value": sum(values) / len(values)})
    return rows, episodes


def _write_csv(path: Path, rows: list[dict]) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    with atomic_write(path, newline="") as f:
        writer = csv.DictWriter(f, fieldnames=COLUMNS)
        writer.writeheader()
        writer.writerows(rows)


def aggregate(params: Params) -> int:
    rows, episodes = [], []
    for name in [*params.policies, *params.image_free_policies]:
        columns = policy_columns(params, name)
        for repeat in range(params.eval_repeats(name) * len(params.replicates(name))):
            path = eval_record(name, repeat)
            if not path.is_file():
                raise FileNotFoundError(f"evaluation record missing: {path} (run `vkt evaluate {name}`)")
            record = read_record(path)
            try:
                seeded = columns | {"train_seed": record.get("train_seed", columns["train_seed"])}  # a replicate's
                rows.extend(record_rows(record, seeded))
                episodes.extend(episode_rows(record, seeded))
            except (KeyError, TypeError, ValueError) as err:
                raise ValueError(f"{path}: not an evaluation record ({type(err).__name__}: {err})") from err
        path = held_out_record(name)
        if not path.is_file():
            raise FileNotFoundError(f"held-out errors missing: {path} (run `vkt evaluate {name}`)")
        try:
            held_out, held_out_episodes = held_out_rows(read_record(path), columns)
        except (KeyError, TypeError, ValueError) as err:
            raise ValueError(f"{path}: not a held-out record ({type(err).__name__}: {err})") from err
        rows.extend(held_out)
        episodes.extend(held_out_episodes)
    _write_csv(RESULTS_CSV, rows)
    _write_csv(EPISODES_CSV, episodes)
    headline = {}
    for row in rows:
        if row["task"] == "" and not row["metric"].startswith(("success_step", HELD_OUT)):
            headline.setdefault(row["policy"], []).append(float(row["value"]))
    metrics = {policy: {"mean": sum(v) / len(v), "repeats": len(v)} for policy, v in headline.items()}
    write_record(RESULTS_CSV.parent / "metrics.json", metrics)
    return len(rows)
