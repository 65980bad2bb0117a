"""Play-like demonstrations: long episodes of consecutive subtasks, each segment annotated with its instruction.

Calvin's training data is teleoperated play with language annotations on windows of it. Here the scripted
expert plays a random feasible sequence from a seeded initial state, subtask after subtask without resets, and each
subtask becomes a `vkt_data.Segment` (its steps, a randomly drawn training annotation of its task, never a
held-out evaluation phrasing, and the task's name). A subtask whose oracle does not fire at the end of its plan
ends the episode; the segments before it are kept.
"""

from __future__ import annotations

import logging
from dataclasses import replace

import numpy as np

from vkt_chain import KinematicChain
from vkt_core.interfaces import Observation
from vkt_data import Episode
from vkt_data.episode import Segment
from vkt_envs.calvin import layout
from vkt_envs.calvin.env import CalvinEnv
from vkt_envs.calvin.expert import CalvinExpert
from vkt_envs.calvin.oracle import succeeded
from vkt_envs.calvin.sequences import sample_sequence
from vkt_envs.calvin.symbolic import from_initial, from_scene, infeasible
from vkt_envs.calvin.tasks import TASKS, training_instruction
from vkt_envs.recording import to_episode

log = logging.getLogger(__name__)
SUBTASKS = 5  # subtasks of a play episode at most


def rollout_play(env: CalvinEnv, seed: int, task: str, chain: KinematicChain, n_points: int) -> Episode | None:
    """One play episode from `seed`: its scene, and a generator seeded with it for the sequence of up to SUBTASKS
    feasible subtasks and their training phrasings; None where no sequence is feasible or the first subtask fails
    (the recorder then tries the next seed, `vkt_envs.recording.record_tasks`). `task` is unused: play chooses."""
    rng = np.random.default_rng(seed)
    tasks = sample_sequence(rng, from_initial(layout.initial_state(seed)), SUBTASKS)
    return None if tasks is None else play_sequence(env, seed, tasks, rng, chain, n_points)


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
