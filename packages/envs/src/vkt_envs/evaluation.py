"""Policies in the loop: seeded episodes in parallel worker processes, JSON records, optional videos.

Episode i of a run is seeded `start_seed + i` (as LeRobot's evaluation does). Workers are spawned processes
(MuJoCo's and PyBullet's software renderers are not fork-safe); each builds its own environment and policy
from picklable factories, once, and reuses them for the episodes it is handed. The policy factory receives the
environment, so a scripted expert (which reads the simulator's state) is evaluated like any learned policy.
Inside `episode_journal(path)` a run keeps its finished episodes in `path` as it goes, and a run started again
on the same episodes runs only those it lacks (the evaluate stage's resume within a run).
"""

from __future__ import annotations

import contextlib
import logging
import os
import pickle
import time
from collections.abc import Callable, Sequence
from concurrent.futures import ProcessPoolExecutor, as_completed
from dataclasses import asdict, dataclass
from multiprocessing import get_context
from pathlib import Path
from typing import TypeVar

import numpy as np
import torch
from tqdm import tqdm

from vkt_chain import draw_point_sets
from vkt_core.atomic_files import atomic_path
from vkt_core.evaluation import SUCCESS_RATE, EvaluationRecord
from vkt_core.interfaces import ChainForecaster, Env, Policy
from vkt_data.cpus import usable_cpus

log = logging.getLogger(__name__)


def _count(value, name: str, optional: bool) -> None:
    if optional and value is None:
        return
    if not isinstance(value, int) or isinstance(value, bool) or value < 1:
        default = " or None (the default)" if optional else ""
        raise ValueError(f"{name} must be an integer of at least 1{default}, got {value!r}")


def check_limits(episodes=1, max_steps=None, workers=None) -> None:
    """The counts of an evaluation: `episodes` >= 1 (per task or chain), `max_steps` >= 1 or None (the
    environment's own limit), `workers` >= 1 or None (one per usable CPU). An episode of no steps has no reward
    and a run of no episodes no success rate: both would write a record of nothing (NaN, -Infinity), so both are
    refused."""
    _count(episodes, "episodes", optional=False)
    _count(max_steps, "max_steps", optional=True)
    _count(workers, "workers", optional=True)


@dataclass(frozen=True)
class EpisodeResult:
    seed: int
    success: bool
    steps: int
    max_reward: float
    task: str = ""
    video: str | None = None


def rollout(
    env: Env, policy: Policy, seed: int, task: str | None, max_steps: int, video: Path | None = None
) -> EpisodeResult:
    """One episode of `policy` in `env`; with `video`, frames of the first camera with predicted chains drawn."""
    check_limits(max_steps=max_steps)
    observation = env.reset(seed, task)
    policy.reset(observation.instruction)
    frames, steps, max_reward, success, done = [], 0, -np.inf, False, False
    camera = env.camera_names[0]
    while not done and steps < max_steps:
        chunk = np.atleast_2d(policy.act(observation))
        chains = policy.predicted_chains().get(camera, []) if isinstance(policy, ChainForecaster) else []
        for action in chunk:
            if video is not None:
                frames.append(
                    draw_point_sets(observation.images[camera], chains) if chains else observation.images[camera]
                )
                chains = []  # the forecast belongs to the frame it was made on
            result = env.step(action)
            steps += 1
            observation, done, success = result.observation, result.done, result.success
            max_reward = max(max_reward, result.reward)
            if done or steps >= max_steps:
                break
    if video is not None and frames:
        write_video(frames, video)
    return EpisodeResult(seed, bool(success), steps, float(max_reward), task or "", str(video) if video else None)


def write_video(frames: Sequence[np.ndarray], path: Path, fps: int = 25) -> None:
    """An MP4 (or a GIF, by suffix), written to a temporary file and renamed."""
    import imageio.v2 as imageio

    path.parent.mkdir(parents=True, exist_ok=True)
    with atomic_path(path) as tmp:
        if path.suffix == ".gif":
            imageio.mimsave(tmp, list(frames), duration=1 / fps, loop=0)
        else:
            imageio.mimsave(tmp, list(frames), fps=fps, macro_block_size=1)


class _Worker:
    """Per-process state: the environment and policy, built on the first job and kept for the jobs of the same
    factories (a shared pool's worker rebuilds them when a job brings others)."""

    env: Env | None = None
    policy: Policy | None = None
    factories: tuple = ()


def _share_cores(threads: int) -> None:
    """Runs first in every worker process: its share of the CPUs for torch and for Mesa's llvmpipe rasteriser
    (read when the GL context is made). Left alone, each worker starts a thread per core in both, and two
    workers on two cores ran Meta-World episodes about twice as slowly as one worker alone."""
    os.environ["LP_NUM_THREADS"] = str(threads)
    torch.set_num_threads(threads)


def _in_worker(make_env, make_policy, episode_fn, job) -> object:
    factories = (make_env, make_policy)  # compared by value: a job brings unpickled copies (dataclasses, classes)
    if _Worker.env is None or factories != _Worker.factories:
        if _Worker.env is not None:
            _Worker.env.close()
        _Worker.env, _Worker.factories = make_env(), factories
        _Worker.policy = make_policy(_Worker.env)
    return episode_fn(_Worker.env, _Worker.policy, *job)


_SHARED: dict[int, ProcessPoolExecutor] = {}  # worker count -> the pool `shared_workers` holds open


@contextlib.contextmanager
def shared_workers(workers: int | None = None):
    """Inside the block, every `run_in_workers` call with this many workers (None: one per usable CPU) hands its jobs to
    one pool, whose workers keep the environment and policy they built: the runs of an evaluate stage then pay
    for spawning the workers and building their environment and policy once, not once per run."""
    check_limits(workers=workers)
    count = workers or usable_cpus()
    if count <= 1 or count in _SHARED:  # inline, or already shared by an enclosing block
        yield
        return
    with _pool(count) as pool:
        _SHARED[count] = pool
        try:
            yield
        finally:
            del _SHARED[count]


T = TypeVar("T")


def in_shared_worker(fn: Callable[..., T], *args, workers: int | None = None) -> T:
    """fn(*args) in a worker of the enclosing `shared_workers(workers)` block's pool, whose workers have already
    imported and built what a policy needs (fn and its arguments are pickled), else in this process."""
    pool = _SHARED.get(workers or usable_cpus())
    return fn(*args) if pool is None else pool.submit(fn, *args).result()


def _pool(workers: int) -> ProcessPoolExecutor:
    share = max(1, usable_cpus() // workers)  # of the CPUs this process may run on, not of the node's cores
    return ProcessPoolExecutor(workers, mp_context=get_context("spawn"), initializer=_share_cores, initargs=(share,))


_JOURNAL: list[Path] = []  # the partial record of the innermost `episode_journal` block
JOURNAL_EVERY_S = 10.0  # at most this often, and when the run stops, the finished episodes are written


@contextlib.contextmanager
def episode_journal(path: str | Path):
    """Inside the block, `run_in_workers` keeps the results of its finished jobs in `path` (pickled, written to a
    temporary file and renamed, every JOURNAL_EVERY_S seconds and when it stops: an error, SIGTERM's SystemExit,
    Ctrl-C), and a call on the same jobs, in the same order, runs only the jobs `path` lacks: its results are
    those of a call never stopped. A journal of other jobs is ignored and written over."""
    _JOURNAL.append(Path(path))
    try:
        yield
    finally:
        _JOURNAL.pop()


class _Journal:
    def __init__(self, path: Path, jobs: Sequence[tuple]):
        self.path, self.jobs, self.written = path, list(jobs), time.monotonic()
        self.results: dict[int, object] = {}
        try:
            saved = pickle.loads(path.read_bytes())
        except FileNotFoundError:
            return
        except (pickle.UnpicklingError, EOFError, AttributeError, ImportError) as err:
            log.warning("%s: not a journal of finished episodes (%s); running every episode", path, err)
            return
        if isinstance(saved, dict) and saved.get("jobs") == self.jobs:
            self.results = dict(saved["results"])
            log.info("%s: resuming after %d of %d finished episodes", path, len(self.results), len(self.jobs))
        else:
            log.info("%s: a journal of other episodes; running every episode", path)

    def save(self, results: dict[int, object], now: bool = False) -> None:
        if not now and time.monotonic() - self.written < JOURNAL_EVERY_S:
            return
        self.path.parent.mkdir(parents=True, exist_ok=True)
        with atomic_path(self.path) as tmp:
            tmp.write_bytes(pickle.dumps({"jobs": self.jobs, "results": results}))
        self.written = time.monotonic()


def run_in_workers(
    make_env: Callable[[], Env],
    make_policy: Callable[[Env], Policy],
    episode_fn: Callable[..., object],
    jobs: Sequence[tuple],
    workers: int | None = None,
    description: str = "evaluate",
) -> list:
    """`episode_fn(env, policy, *job)` for every job, over spawned worker processes that each build one
    environment and policy (inline when workers == 1); results in job order. Every protocol's evaluator
    (single episodes, Calvin's evaluation sequences, Kuka's trials) runs through here. `episode_fn` must be
    importable."""
    check_limits(workers=workers)
    if not jobs:
        raise ValueError(f"{description}: no episodes to run (episodes must be at least 1)")
    workers = workers or usable_cpus()
    shared = _SHARED.get(workers)
    journal = _Journal(_JOURNAL[-1], jobs) if _JOURNAL else None
    results: dict[int, object] = dict(journal.results) if journal else {}
    pending = [i for i in range(len(jobs)) if i not in results]
    workers = min(workers, max(len(pending), 1))

    def finished(i: int, result: object) -> None:
        results[i] = result
        progress.update()
        if journal is not None:
            journal.save(results)

    with tqdm(total=len(jobs), initial=len(results), desc=description, unit="episode") as progress:
        try:
            if workers <= 1:
                try:
                    for i in pending:
                        finished(i, _in_worker(make_env, make_policy, episode_fn, jobs[i]))
                finally:
                    if _Worker.env is not None:
                        _Worker.env.close()
                    _Worker.env = _Worker.policy = None
            else:
                with contextlib.nullcontext(shared) if shared is not None else _pool(workers) as pool:
                    futures = {pool.submit(_in_worker, make_env, make_policy, episode_fn, jobs[i]): i for i in pending}
                    for future in as_completed(futures):
                        finished(futures[future], future.result())
        finally:
            if journal is not None and len(results) > len(journal.results):
                journal.save(results, now=True)
    return [results[i] for i in range(len(jobs))]


def rollout_job(env: Env, policy: Policy, seed: int, task, max_steps, video) -> EpisodeResult:
    """One `rollout` as a worker job (seed, task, step limit or None, video path or None)."""
    check_limits(max_steps=max_steps)  # 0 or -3 is refused, not read as "the environment's limit"
    return rollout(env, policy, seed, task, max_steps or env.max_steps, Path(video) if video else None)


def evaluate_tasks(
    make_env: Callable[[], Env],
    make_policy: Callable[[Env], Policy],
    tasks: Sequence[str],
    episodes: int,
    start_seed: int,
    workers: int | None = None,
    max_steps: int | None = None,
    description: str = "evaluate",
) -> EvaluationRecord:
    """The RLBench-style protocol (also ALOHA's, with one task): `episodes` seeded episodes of every task;
    the success rate of each task and their mean."""
    check_limits(episodes, max_steps, workers)
    if not tasks:
        raise ValueError(f"{description}: no tasks to run")
    jobs = [(start_seed + i, task, max_steps, None) for task in tasks for i in range(episodes)]
    results = run_in_workers(make_env, make_policy, rollout_job, jobs, workers, description)
    per_task = {t: float(np.mean([r.success for r in results if r.task == t])) for t in tasks}
    mean = float(np.mean(list(per_task.values())))
    return EvaluationRecord(SUCCESS_RATE, mean, per_task, episodes=tuple(asdict(r) for r in results))
