"""The paper's real-robot protocol in simulation: 65 trials over random layouts, success per object as k/n.

The trials take the object-container pairs evaluated in turn, in the order of PAIRS (the blue box's pairs, then
the red box's): with the paper's 18 pairs, trial i asks for object i mod 9 and, alternating every 9 trials, the
blue or the red box (so each object gets 7 or 8 trials). Trial i runs on its own layout, seed `start_seed + i`
(an evaluation seed, `vkt_envs.seeds`). Trials run in spawned worker processes with the machinery of
`vkt_envs.evaluation` (environment and policy built once per worker; the policy factory receives the env).
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import asdict

from vkt_core.evaluation import SUCCESS_RATE, EvaluationRecord
from vkt_core.interfaces import Env, Policy
from vkt_envs.evaluation import EpisodeResult, rollout_job, run_in_workers
from vkt_envs.kuka.objects import CONTAINERS, OBJECTS, parse_task, task_name
from vkt_envs.seeds import EVALUATION

TRIALS = 65  # the paper's
PAIRS = tuple(task_name(o, c) for c in CONTAINERS for o in OBJECTS)  # the trial order: objects in turn per box


def trial_tasks(trials: int = TRIALS, tasks: Sequence[str] | None = ()) -> list[str]:
    """The task of each trial: the pairs of `tasks` (default: every pair, the paper's 18) in turn, in PAIRS order."""
    if trials < 1:
        raise ValueError(f"kuka: the number of trials must be at least 1, got {trials}")
    chosen = set(tasks or PAIRS)
    if chosen - set(PAIRS):
        raise ValueError(f"kuka: unknown tasks {sorted(chosen - set(PAIRS))}; expected some of {list(PAIRS)}")
    pairs = [t for t in PAIRS if t in chosen]
    return [pairs[i % len(pairs)] for i in range(trials)]


def evaluate_trials(
    make_env: Callable[[], Env],
    make_policy: Callable[[Env], Policy],
    trials: int = TRIALS,
    start_seed: int = EVALUATION.start,
    workers: int | None = None,
    tasks: Sequence[str] | None = (),
    max_steps: int | None = None,
    description: str = "kuka trials",
) -> list[EpisodeResult]:
    """Every trial over the pairs `tasks` (default: all), in order, at most `max_steps` actions each (default:
    the environment's one); each result names its seed and task."""
    jobs = [(start_seed + i, task, max_steps, None) for i, task in enumerate(trial_tasks(trials, tasks))]
    return run_in_workers(make_env, make_policy, rollout_job, jobs, workers, description)


def summarize_trials(results: Sequence[EpisodeResult]) -> EvaluationRecord:
    """Overall success and, as the paper reports it, each object's successes of its trials (k of n)."""
    if not results:
        raise ValueError("kuka: no trial results to summarize")
    per_object: dict[str, tuple[int, int]] = {}
    for r in results:
        name = OBJECTS[parse_task(r.task)[0]].name
        k, n = per_object.get(name, (0, 0))
        per_object[name] = (k + int(r.success), n + 1)
    rate = sum(int(r.success) for r in results) / len(results)
    return EvaluationRecord(SUCCESS_RATE, rate, groups=per_object, episodes=tuple(asdict(r) for r in results))
