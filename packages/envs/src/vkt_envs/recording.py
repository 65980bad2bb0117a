"""Recording demonstrations: an expert rolls out in its environment, and every step becomes part of an Episode
with its images, joint positions, action, cameras and the ground-truth chain of every camera (vkt_chain)."""

from __future__ import annotations

import logging
from collections.abc import Iterator

import numpy as np
import torch
from tqdm import tqdm

from vkt_chain import load_robot_spec, project_points
from vkt_data import Episode
from vkt_envs.interfaces import Env, ExpertFactory, Observation
from vkt_envs.seeds import DEMONSTRATION, checked, demonstration_seed

log = logging.getLogger(__name__)


def record(
    env: Env,
    make_expert: ExpertFactory,
    episodes: int,
    seed: int = 0,
    task: str | None = None,
    n_points: int = 100,
    keep_failures: bool = False,
    max_attempts: int | None = None,
) -> Iterator[Episode]:
    """`episodes` demonstrations from seeds seed, seed + 1, ... (demonstration seeds, `vkt_envs.seeds`); failed
    rollouts are skipped (and the next seed tried, at most `max_attempts` seeds in all, default 3 x episodes) unless
    `keep_failures`."""
    chain = load_robot_spec(env.robot).chain()
    max_attempts = max_attempts or 3 * episodes
    kept = 0
    with tqdm(total=episodes, desc=f"record {env.name}/{task or env.tasks[0]}", unit="episode") as progress:
        for attempt in range(max_attempts):
            if kept == episodes:
                return
            episode = rollout_expert(env, make_expert, demonstration_seed(seed + attempt), task, chain, n_points)
            if episode.metadata["success"] or keep_failures:
                kept += 1
                progress.update()
                yield episode
    if kept < episodes:
        raise RuntimeError(
            f"{env.name}/{task}: the expert succeeded in only {kept} of {max_attempts} seeds from {seed}; "
            f"{episodes} demonstrations were asked for"
        )


ATTEMPTS = 3  # seeds a demo of `record_tasks` tries before it gives up


def task_seed(seed: int, task_index: int, demo: int, attempt: int = 0, seeds: range = DEMONSTRATION) -> int:
    """The seed of attempt `attempt` (< ATTEMPTS) at demo `demo` of task `task_index`: a seed of `seeds`
    (`vkt_envs.seeds`: DEMONSTRATION, or VALIDATION for held-out demonstrations), offset from its start."""
    return checked(seeds.start + seed + 10_000 * task_index + 50 * demo + attempt, seeds)


def record_tasks(
    env: Env,
    make_expert: ExpertFactory,
    tasks: tuple[str, ...],
    demos_per_task: int,
    seed: int = 0,
    n_points: int = 100,
    skip: int = 0,
    seeds: range = DEMONSTRATION,
) -> Iterator[tuple[int, Episode]]:
    """(index, episode) for `demos_per_task` successful demonstrations of each task, indexed task-major, from
    seeds of `seeds` (`task_seed`); the first `skip` are not simulated at all (a resumed `prepare`), since every
    demo has seeds of its own."""
    chain = load_robot_spec(env.robot).chain()
    total = len(tasks) * demos_per_task
    with tqdm(total=total, initial=min(skip, total), desc=f"record {env.name}", unit="episode") as progress:
        for t, task in enumerate(tasks):
            for d in range(demos_per_task):
                index = t * demos_per_task + d
                if index < skip:
                    continue
                first = task_seed(seed, t, d, seeds=seeds)
                for attempt in range(ATTEMPTS):
                    attempt_seed = task_seed(seed, t, d, attempt, seeds)
                    episode = rollout_expert(env, make_expert, attempt_seed, task, chain, n_points)
                    if episode.metadata["success"]:
                        break
                else:
                    raise RuntimeError(f"{env.name}/{task}: the expert failed seeds {first}..{first + ATTEMPTS - 1}")
                progress.update()
                yield index, episode


def rollout_expert(env: Env, make_expert: ExpertFactory, seed: int, task: str | None, chain, n_points: int) -> Episode:
    observation = env.reset(seed, task)
    expert = make_expert(env)
    expert.reset(observation.instruction)
    steps: list[Observation] = []
    actions: list[np.ndarray] = []
    success, done = False, False
    while not done and len(actions) < env.max_steps:
        for action in expert.act(observation):
            steps.append(observation)
            actions.append(np.asarray(action, dtype=np.float32))
            result = env.step(action)
            observation, done, success = result.observation, result.done, result.success
            if done or len(actions) >= env.max_steps:
                break
    return to_episode(env, task, steps, np.stack(actions), chain, n_points, {"seed": seed, "success": bool(success)})


def to_episode(
    env: Env, task, steps: list[Observation], actions: np.ndarray, chain, n_points: int, metadata
) -> Episode:
    cameras = env.camera_names
    q = np.stack([s.joint_positions for s in steps])  # (S, J)
    points = chain.points_3d(torch.from_numpy(q), n_points=n_points)  # (S, N, 3)
    pixels, visible = [], []
    for s, step in enumerate(steps):  # cameras may move (wrist cameras), so each step has its own
        projected = project_points(points[s], [step.cameras[c] for c in cameras])  # (C, N, 2)
        pixels.append(projected.pixels)
        visible.append(projected.visible)
    return Episode(
        env=env.name,
        robot=env.robot,
        task=task or env.tasks[0],
        instruction=steps[0].instruction,
        camera_names=cameras,
        images={c: np.stack([s.images[c] for s in steps]) for c in cameras},
        joint_positions=q,
        actions=actions,
        intrinsics=np.stack([[s.cameras[c].intrinsics for c in cameras] for s in steps]),
        world_to_camera=np.stack([[s.cameras[c].world_to_camera for c in cameras] for s in steps]),
        chains=torch.stack(pixels).numpy().astype(np.float32),
        chain_visible=torch.stack(visible).numpy(),
        metadata=metadata,
    )
