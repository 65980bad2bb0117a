"""The paper's 90 Kuka demonstrations: 5 per object-container pair, from the scripted expert, successes only.

A demonstration is the one pick-and-place action of an episode with the frames of its motion: every
`frame_every`-th motion step becomes an episode step (image, joints, camera, chain label), and every step carries
the episode's action, the 8-d pick and place pose that the learner's head predicts.
"""

from __future__ import annotations

import logging
from collections.abc import Iterator

import numpy as np
from tqdm import tqdm

from vkt_chain import load_robot_spec
from vkt_data import Episode
from vkt_envs.kuka.env import KukaEnv
from vkt_envs.kuka.expert import KukaExpert
from vkt_envs.kuka.objects import TASKS
from vkt_envs.recording import to_episode
from vkt_envs.seeds import DEMONSTRATION, checked

log = logging.getLogger(__name__)
PER_PAIR = 5  # the paper's 90 demonstrations = 9 objects x 2 containers x 5
MAX_ATTEMPTS = 4  # seeds tried per demonstration asked for


def demo_seed(seed: int, pair: int, attempt: int, seeds: range = DEMONSTRATION) -> int:
    """The seed of attempt `attempt` at the demonstrations of pair `pair`: seed + 1000 pair + attempt from the
    start of `seeds` (`vkt_envs.seeds`: DEMONSTRATION, or VALIDATION for held-out ones), checked to lie in it."""
    return checked(seeds.start + seed + 1000 * pair + attempt, seeds)


def record_demos(
    env: KukaEnv,
    per_pair: int = PER_PAIR,
    seed: int = 0,
    n_points: int = 100,
    tasks: tuple[str, ...] = TASKS,
    max_attempts: int = MAX_ATTEMPTS,
    seeds: range = DEMONSTRATION,
) -> Iterator[Episode]:
    """`per_pair` successful demonstrations of every task; pair p tries seeds seed + 1000 p, + 1, ... of `seeds`
    (`demo_seed`, at most `max_attempts` x per_pair of them), skipping the expert's failures."""
    if not env.config.record_frames:
        raise ValueError("kuka: record_demos needs an environment made with record_frames=True")
    chain = load_robot_spec(env.robot).chain()
    expert = KukaExpert(env)
    with tqdm(total=per_pair * len(tasks), desc="record kuka demos", unit="demo") as progress:
        for p, task in enumerate(tasks):
            kept = 0
            for attempt in range(max_attempts * per_pair):
                if kept == per_pair:
                    break
                episode_seed = demo_seed(seed, p, attempt, seeds)
                observation = env.reset(episode_seed, task)
                expert.reset(observation.instruction)
                action = expert.act(observation)[0]
                result = env.step(action)
                if not result.success:
                    log.info("kuka demo %s seed %d: the expert failed; trying the next seed", task, episode_seed)
                    continue
                frames = [*result.info["frames"], result.observation]
                actions = np.repeat(action[None].astype(np.float32), len(frames), axis=0)
                metadata = {"seed": episode_seed, "success": True, "macro_action": "pick_and_place"}
                kept += 1
                progress.update()
                yield to_episode(env, task, frames, actions, chain, n_points, metadata)
            if kept < per_pair:
                raise RuntimeError(
                    f"kuka: the expert succeeded in only {kept} of {max_attempts * per_pair} seeds for {task}"
                )
