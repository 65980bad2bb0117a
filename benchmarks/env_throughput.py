"""Environment throughput: steps per second with rendering, per environment and resolution, on one worker and on
every core; and expert demonstrations recorded per minute (with their chain labels).

    python benchmarks/env_throughput.py                        # aloha and metaworld, their default sizes
    python benchmarks/env_throughput.py --envs metaworld --sizes 64x64,128x128 --steps 200
    python benchmarks/env_throughput.py --envs kuka,calvin     # any environment of vkt_envs.registry

Prints `name: value` lines. A step is the environment's `step` with the expert's action (the expert's own time is
not counted), rendering every camera of the environment's default configuration at the given size; "all cores" runs
one environment per core in spawned processes, started together, and adds their rates. Demonstrations are recorded
with `vkt_envs.recording.record_tasks` and the expert at the environment's default configuration (failed rollouts
are retried and count against the rate); on every core, all demonstrations over the slowest worker's time. Rates are
steady state: building environments and starting processes are not counted.
"""

from __future__ import annotations

import argparse
import logging
import time
from concurrent.futures import ProcessPoolExecutor
from multiprocessing import Manager, get_context

from vkt_data import usable_cpus
from vkt_envs import registry

# Per environment: the task the benchmark runs and the image sizes it tries by default (width x height). An
# environment of the registry that is not listed runs its first task at DEFAULT_SIZES.
BENCHMARKS = {
    "aloha": {"task": None, "sizes": ("80x60", "160x120", "320x240")},  # 4:3 as gym-aloha's cameras
    "metaworld": {"task": "drawer-open", "sizes": ("64x64", "128x128", "224x224")},  # 224: the paper's ViT input
}
DEFAULT_SIZES = ("64x64", "128x128")


def parse_size(text: str) -> tuple[int, int]:
    try:
        width, height = (int(v) for v in text.lower().split("x"))
    except ValueError as err:
        raise argparse.ArgumentTypeError(f"a size is WIDTHxHEIGHT in pixels, got {text!r}") from err
    return width, height


def step_rate(name: str, size: tuple[int, int] | None, steps: int, barrier=None) -> tuple[int, float]:
    """Steps and seconds of `steps` expert-driven env steps (with resets) at `size`; after `barrier`, if given."""
    options = {"width": size[0], "height": size[1]} if size else {}
    env = registry.make_env(name, **options)
    task = BENCHMARKS.get(name, {}).get("task")
    expert = registry.make_expert(name, env)
    observation = env.reset(0, task)
    expert.reset(observation.instruction)
    if barrier is not None:
        barrier.wait()
    done_steps, seconds, seed = 0, 0.0, 0
    while done_steps < steps:
        for action in expert.act(observation):
            started = time.perf_counter()
            result = env.step(action)
            seconds += time.perf_counter() - started
            done_steps += 1
            observation = result.observation
            if result.done or done_steps >= steps:
                break
        if result.done:
            seed += 1
            observation = env.reset(seed, task)
            expert.reset(observation.instruction)
    env.close()
    return done_steps, seconds


def demonstrations(name: str, episodes: int, seed: int, barrier=None) -> tuple[int, float]:
    """Demonstrations recorded and the seconds it took, at the environment's default configuration."""
    from vkt_envs.recording import expert_rollout, record_tasks

    env = registry.make_env(name)
    task = BENCHMARKS.get(name, {}).get("task") or env.tasks[0]
    rollout = expert_rollout(registry.environment(name).make_expert)
    env.reset(seed, task)  # the first render makes the GL context: not part of recording
    if barrier is not None:
        barrier.wait()
    started = time.perf_counter()
    count = sum(1 for _ in record_tasks(env, rollout, (task,), episodes, seed=seed))
    seconds = time.perf_counter() - started
    env.close()
    return count, seconds


def parallel(function, jobs: list[tuple]) -> list:
    """`function(*job)` for every job, each in its own spawned process, all at once."""
    with ProcessPoolExecutor(len(jobs), mp_context=get_context("spawn")) as pool:
        return [f.result() for f in [pool.submit(function, *job) for job in jobs]]


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--envs", default="aloha,metaworld", help="comma-separated names of vkt_envs.registry")
    parser.add_argument("--sizes", default=None, help="comma-separated WIDTHxHEIGHT; default per environment")
    parser.add_argument("--steps", type=int, default=100, help="steps per worker and size")
    parser.add_argument("--demos", type=int, default=2, help="demonstrations per worker")
    parser.add_argument("--workers", type=int, default=usable_cpus(), help="'all cores': the CPUs this process may use")
    args = parser.parse_args()
    logging.basicConfig(level=logging.WARNING)

    for name in args.envs.split(","):
        registry.environment(name)  # an unknown name fails here, with the known ones
        sizes = args.sizes.split(",") if args.sizes else BENCHMARKS.get(name, {}).get("sizes", DEFAULT_SIZES)
        probe = registry.make_env(name)
        cameras = ",".join(probe.camera_names)
        probe.close()
        for text in sizes:
            size = parse_size(text)
            label = f"{name} [{cameras}] {size[0]}x{size[1]}"
            count, seconds = step_rate(name, size, args.steps)
            print(f"{label} steps/s, 1 worker: {count / seconds:.1f}", flush=True)
            with Manager() as manager:
                barrier = manager.Barrier(args.workers)
                jobs = [(name, size, args.steps, barrier)] * args.workers
                rates = [count / seconds for count, seconds in parallel(step_rate, jobs)]
            print(f"{label} steps/s, {args.workers} workers: {sum(rates):.1f}", flush=True)
        count, seconds = demonstrations(name, args.demos, 0)
        print(f"{name} demonstrations/min, 1 worker: {60 * count / seconds:.2f}", flush=True)
        with Manager() as manager:
            barrier = manager.Barrier(args.workers)
            jobs = [(name, args.demos, i * args.demos, barrier) for i in range(args.workers)]
            results = parallel(demonstrations, jobs)
        total, slowest = sum(c for c, _ in results), max(s for _, s in results)
        print(f"{name} demonstrations/min, {args.workers} workers: {60 * total / slowest:.2f}", flush=True)


if __name__ == "__main__":
    main()
