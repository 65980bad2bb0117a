"""Play-like demonstrations: long episodes of consecutive subtasks, each segment annotated with its instruction.

Calvin's training data is teleoperated play with language annotations on windows of it. Here the scripted
expert plays a random feasible sequence from a seeded initial state, subtask after subtask without resets, and each
subtask becomes a `vkt_data.Segment` (its steps, a randomly drawn training annotation of its task, never a
held-out evaluation phrasing, and the task's name). A subtask whose oracle does not fire at the end of its plan
ends the episode; the segments before it are kept.
"""

from __future__ import annotations

import logging
from collections.abc import Iterator
from dataclasses import replace

import numpy as np
from tqdm import tqdm

from vkt_chain import load_robot_spec
from vkt_data import Episode
from vkt_data.episode import Segment
from vkt_envs.calvin import layout
from vkt_envs.calvin.env import CalvinEnv
from vkt_envs.calvin.expert import CalvinExpert
from vkt_envs.calvin.oracle import succeeded
from vkt_envs.calvin.sequences import sample_sequence
from vkt_envs.calvin.symbolic import from_initial, from_scene, infeasible
from vkt_envs.calvin.tasks import TASKS, training_instruction
from vkt_envs.interfaces import Observation
from vkt_envs.recording import to_episode
from vkt_envs.seeds import DEMONSTRATION, draw

log = logging.getLogger(__name__)


def record_play(
    env: CalvinEnv,
    episodes: int,
    seed: int = 0,
    subtasks: int = 5,
    n_points: int = 100,
    max_attempts: int | None = None,
    seeds: range = DEMONSTRATION,
) -> Iterator[Episode]:
    """`episodes` play episodes of up to `subtasks` segments each; episode e's scene seed (drawn from `seeds`,
    `vkt_envs.seeds`: DEMONSTRATION, or VALIDATION for held-out ones) and sequence come from one generator seeded
    with `seed`, so the same call gives the same episodes."""
    if episodes < 1 or subtasks < 1:
        raise ValueError(f"calvin: record_play needs episodes >= 1 and subtasks >= 1, got {episodes}, {subtasks}")
    chain_model = load_robot_spec(env.robot).chain()
    rng = np.random.default_rng(seed)
    kept = 0
    with tqdm(total=episodes, desc="record calvin play", unit="episode") as progress:
        for _ in range(max_attempts or 3 * episodes):
            if kept == episodes:
                return
            scene_seed = draw(rng, seeds)
            tasks = sample_sequence(rng, from_initial(layout.initial_state(scene_seed)), subtasks)
            if tasks is None:
                continue
            episode = play_sequence(env, scene_seed, tasks, rng, chain_model, n_points)
            if episode is not None:
                kept += 1
                progress.update()
                yield episode
    if kept < episodes:
        raise RuntimeError(f"calvin: only {kept} of {episodes} play episodes succeeded in their first subtask")


def play_sequence(env: CalvinEnv, scene_seed: int, tasks, rng, chain_model, n_points: int) -> Episode | None:
    """The expert plays `tasks` in a row; None when even the first subtask fails."""
    steps: list[Observation] = []
    actions: list[np.ndarray] = []
    segments: list[Segment] = []
    observation = env.reset(scene_seed, tasks[0])
    for name in tasks:
        blocked = infeasible(TASKS[name], from_scene(env.scene.snapshot()))
        if blocked is not None:  # the scene left the sampled plan (a stack that toppled, a block that slid)
            log.info("calvin play: scene %d, subtask %s no longer applies (%s)", scene_seed, name, blocked)
            break
        instruction = training_instruction(name, rng)
        observation = env.begin(name, instruction)
        expert = CalvinExpert(env)
        expert.reset(instruction)
        start = len(actions)
        while expert.remaining != 0:
            for action in expert.act(observation):
                steps.append(observation)
                actions.append(np.asarray(action, dtype=np.float32))
                observation = env.step(action).observation
        if not succeeded(env.task, env.start, env.scene.snapshot()):
            log.info("calvin play: scene %d, subtask %s failed; keeping %d segments", scene_seed, name, len(segments))
            del steps[start:], actions[start:]
            break
        segments.append(Segment(start, len(actions), instruction, name))
    if not segments:
        return None
    metadata = {"seed": scene_seed, "success": True, "subtasks": len(segments)}
    episode = to_episode(env, "play", steps, np.stack(actions), chain_model, n_points, metadata)
    return replace(episode, instruction=segments[0].instruction, segments=tuple(segments))
