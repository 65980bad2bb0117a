"""The paper's real-robot protocol in simulation: 65 trials over random layouts, success per object as k/n.

Trial i asks for object i mod 9 and, alternating every 9 trials, the blue or the red box (so each object gets 7
or 8 trials), on the layout of seed `start_seed + i`. Trials run in spawned worker processes with the machinery
of `vkt_envs.evaluation` (environment and policy built once per worker; the policy factory receives the env).
"""

from __future__ import annotations

from collections.abc import Callable, Sequence

from vkt_envs.evaluation import EpisodeResult, rollout_job, run_in_workers
from vkt_envs.kuka.objects import CONTAINERS, OBJECTS, parse_task, task_name
from vkt_envs.protocols import Env, Policy

TRIALS = 65  # the paper's


def trial_tasks(trials: int = TRIALS) -> list[str]:
    """The task of each trial: objects in turn, containers alternating every len(OBJECTS) trials."""
    if trials < 1:
        raise ValueError(f"kuka: the number of trials must be at least 1, got {trials}")
    objects, containers = list(OBJECTS), list(CONTAINERS)
    return [
        task_name(objects[i % len(objects)], containers[(i // len(objects)) % len(containers)]) for i in range(trials)
    ]


def evaluate_trials(
    make_env: Callable[[], Env],
    make_policy: Callable[[Env], Policy],
    trials: int = TRIALS,
    start_seed: int = 1000,
    workers: int | None = None,
    description: str = "kuka trials",
) -> list[EpisodeResult]:
    """Every trial, in order; each result names its seed and task."""
    jobs = [(start_seed + i, task, None, None) for i, task in enumerate(trial_tasks(trials))]
    return run_in_workers(make_env, make_policy, rollout_job, jobs, workers, description)


def summarize_trials(results: Sequence[EpisodeResult]) -> dict:
    """Overall and per-object success, as the paper reports it ("k/n")."""
    if not results:
        raise ValueError("kuka: no trial results to summarize")
    per_object: dict[str, list[int]] = {}
    for r in results:
        name = OBJECTS[parse_task(r.task)[0]].name
        counts = per_object.setdefault(name, [0, 0])
        counts[0] += int(r.success)
        counts[1] += 1
    successes = sum(int(r.success) for r in results)
    return {
        "trials": len(results),
        "success_rate": successes / len(results),
        "overall": f"{successes}/{len(results)}",
        "per_object": {name: f"{k}/{n}" for name, (k, n) in per_object.items()},
    }
