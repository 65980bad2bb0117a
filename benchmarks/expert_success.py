"""Scripted-expert success rates, per environment and task, through the evaluator (episode i seeded start + i).

    python benchmarks/expert_success.py aloha --episodes 50
    python benchmarks/expert_success.py metaworld --episodes 20 --cameras front
    python benchmarks/expert_success.py metaworld --tasks drawer-open,push --episodes 5

Prints `name: value` lines: per task the success count and rate, the mean and largest episode length of the
successes. Images are rendered small (they do not change what the expert does); every core runs episodes.
Any environment of `vkt_envs.registry` can be named.
"""

from __future__ import annotations

import argparse
import functools
import logging
import time

import numpy as np

from vkt_envs import registry
from vkt_envs.evaluation import evaluate_tasks


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("env", choices=sorted(registry.ENVIRONMENTS))
    parser.add_argument("--tasks", default=None, help="comma-separated; default every task of the environment")
    parser.add_argument("--episodes", type=int, default=20)
    parser.add_argument("--start-seed", type=int, default=0, help="demonstrations are recorded from seed 0")
    parser.add_argument("--cameras", default=None, help="comma-separated; default the environment's own")
    parser.add_argument("--size", type=int, default=32, help="image width and height, pixels")
    parser.add_argument("--workers", type=int, default=None, help="default every core")
    args = parser.parse_args()
    logging.basicConfig(level=logging.WARNING)

    options = {"width": args.size, "height": args.size}
    if args.cameras:
        options["cameras"] = tuple(args.cameras.split(","))
    make_env = functools.partial(registry.make_env, args.env, **options)
    make_expert = functools.partial(registry.make_expert, args.env)
    probe = make_env()
    tasks = args.tasks.split(",") if args.tasks else list(probe.tasks)
    probe.close()
    rates = []
    for task in tasks:
        started = time.perf_counter()
        record = evaluate_tasks(
            make_env,
            make_expert,
            [task],
            args.episodes,
            args.start_seed,
            args.workers,
            description=f"{args.env}/{task}",
        )
        results = record.episodes
        steps = [r["steps"] for r in results if r["success"]]
        successes = sum(r["success"] for r in results)
        rates.append(successes / len(results))
        name = f"{args.env}/{task}"
        print(f"{name} expert success: {successes}/{len(results)} ({100 * successes / len(results):.0f}%)")
        if steps:
            print(f"{name} steps of successes (mean, max): {np.mean(steps):.0f}, {max(steps)}")
        failed = [r["seed"] for r in results if not r["success"]]
        if failed:
            print(f"{name} failed seeds: {failed}")
        print(f"{name} seconds: {time.perf_counter() - started:.0f}", flush=True)
    print(f"{args.env} mean expert success over {len(tasks)} tasks: {100 * np.mean(rates):.1f}%")


if __name__ == "__main__":
    main()
