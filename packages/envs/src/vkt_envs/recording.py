"""Recording demonstrations, the one recorder of every environment: a rollout (the scripted expert's, or an
environment's own: Calvin's play, Kuka's macro actions) from each demonstration's seeds, and every step becomes
part of an Episode with its images, joint positions, action, cameras and the ground-truth chain of every camera
(vkt_chain)."""

from __future__ import annotations

import functools
import logging
from collections.abc import Iterator, Sequence
from typing import Protocol

import numpy as np
import torch
from tqdm import tqdm

from vkt_chain import KinematicChain, load_robot_spec, project_points
from vkt_core.interfaces import Env, ExpertFactory, Observation
from vkt_data import Episode
from vkt_envs.seeds import ATTEMPTS, DEMONSTRATION, episode_seed

log = logging.getLogger(__name__)


class Rollout(Protocol):
    """One demonstration from `seed`: an Episode whose metadata says whether it succeeded, or None when there is
    nothing to keep. The expert's step-by-step rollout (`expert_rollout`), or an environment's own (Calvin's play,
    Kuka's macro actions)."""

    def __call__(self, env: Env, seed: int, task: str, chain: KinematicChain, n_points: int) -> Episode | None: ...


def expert_rollout(make_expert: ExpertFactory) -> Rollout:
    """The scripted expert of `make_expert`, acting step by step until the episode ends (`rollout_expert`)."""
    return functools.partial(_expert_rollout, make_expert)


def _expert_rollout(make_expert, env, seed, task, chain, n_points) -> Episode:
    return rollout_expert(env, make_expert, seed, task, chain, n_points)


def record_tasks(
    env: Env,
    rollout: Rollout,
    tasks: Sequence[str],
    demos_per_task: int,
    seed: int = 0,
    n_points: int = 100,
    skip: int = 0,
    seeds: range = DEMONSTRATION,
) -> Iterator[tuple[int, Episode]]:
    """(index, episode) for `demos_per_task` successful demonstrations of each task, indexed task-major. The
    demonstration of index i tries the seeds `episode_seed(seed, i, 0..ATTEMPTS-1, seeds)` in turn and keeps the
    first success (`vkt_envs.seeds`: DEMONSTRATION, or VALIDATION for held-out demonstrations); every index has
    seeds of its own, so the first `skip` are not simulated at all (a resumed `prepare`)."""
    chain = load_robot_spec(env.robot).chain()
    total = len(tasks) * demos_per_task
    with tqdm(total=total, initial=min(skip, total), desc=f"record {env.name}", unit="episode") as progress:
        for index in range(skip, total):
            task = tasks[index // demos_per_task]
            for attempt in range(ATTEMPTS):
                episode = rollout(env, episode_seed(seed, index, attempt, seeds), task, chain, n_points)
                if episode is not None and episode.metadata["success"]:
                    break
            else:
                first = episode_seed(seed, index, 0, seeds)
                raise RuntimeError(
                    f"{env.name}/{task}: demonstration {index} failed all its seeds {first}..{first + ATTEMPTS - 1}"
                )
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
