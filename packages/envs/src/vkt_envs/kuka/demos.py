"""The paper's 90 Kuka demonstrations: 5 per object-container pair, from the scripted expert, successes only.

A demonstration is the one pick-and-place action of an episode with the frames of its motion: every
`frame_every`-th motion step becomes an episode step (image, joints, camera, chain label), and every step carries
the episode's action, the 8-d pick and place pose that the learner's head predicts.
"""

from __future__ import annotations

import logging

import numpy as np

from vkt_chain import KinematicChain
from vkt_data import Episode
from vkt_envs.kuka.env import KukaEnv
from vkt_envs.kuka.expert import KukaExpert
from vkt_envs.recording import to_episode

log = logging.getLogger(__name__)
PER_PAIR = 5  # the paper's 90 demonstrations = 9 objects x 2 containers x 5


def rollout_pick_and_place(env: KukaEnv, seed: int, task: str, chain: KinematicChain, n_points: int) -> Episode | None:
    """The expert's one pick-and-place action on the layout of `seed`, with the frames of its motion; None where it
    fails (the recorder then tries the demonstration's next seed, `vkt_envs.recording.record_tasks`)."""
    if not env.config.record_frames:
        raise ValueError("kuka: its demonstrations need an environment made with record_frames=True")
    observation = env.reset(seed, task)
    expert = KukaExpert(env)
    expert.reset(observation.instruction)
    action = expert.act(observation)[0]
    result = env.step(action)
    if not result.success:
        log.info("kuka demo %s seed %d: the expert failed; trying the next seed", task, seed)
        return None
    frames = [*result.info["frames"], result.observation]
    actions = np.repeat(action[None].astype(np.float32), len(frames), axis=0)
    metadata = {"seed": seed, "success": True, "macro_action": "pick_and_place"}
    return to_episode(env, task, frames, actions, chain, n_points, metadata)
