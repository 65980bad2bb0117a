"""Meta-World's own scripted policies as experts, acting in the learner's action space.

Each task's policy (`metaworld.policies.ENV_POLICY_MAP`) reads Meta-World's 39-d state observation (privileged:
object and goal positions) and returns a delta action; the expert hands it over in the environment's action space
(the delta clipped to [-1, 1], as Meta-World clips it, or the absolute end-effector target it reaches), so a
recorded demonstration holds the actions a learner is asked to predict, and replaying them through
`MetaWorldSuite.step` takes exactly the policy's steps. Closed loop: one action per call.
"""

from __future__ import annotations

import warnings

import numpy as np

from vkt_core.interfaces import Observation


class MetaWorldExpert:
    """The `Policy` interface over Meta-World's scripted policy for the environment's current task."""

    def __init__(self, env):
        from vkt_envs.metaworld.env import MetaWorldSuite

        if not isinstance(env, MetaWorldSuite):
            raise TypeError(f"the Meta-World expert needs a MetaWorldSuite environment, got {type(env).__name__}")
        self.env = env
        self._policies: dict[str, object] = {}

    def reset(self, instruction: str) -> None:
        pass  # the policies are stateless: each action follows from the current state alone

    def policy(self, task: str):
        if task not in self._policies:
            from metaworld.policies import ENV_POLICY_MAP

            self._policies[task] = ENV_POLICY_MAP[f"{task}-v3"]()
        return self._policies[task]

    def act(self, observation: Observation) -> np.ndarray:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")  # "Constant(s) may be too high": Meta-World clips, as intended
            delta = self.policy(self.env.task).get_action(self.env.metaworld_observation)
        if self.env.config.actions == "delta":
            return np.clip(delta, -1.0, 1.0)[None]
        return self.env.delta_to_target(delta)[None]
