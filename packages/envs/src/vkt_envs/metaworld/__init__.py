"""A 17-task multi-view Meta-World v3 suite (MuJoCo, Sawyer) under the RLBench protocol.

tasks   SUITE: the 17 tasks standing in for the paper's RLBench tasks (the mapping table), instructions
env     MetaWorldSuite: front/left/right cameras, end-effector motion (or absolute target) + gripper, success flag
expert  MetaWorldExpert: Meta-World's scripted policies, in the environment's action space

    from vkt_envs.metaworld import make_env, make_expert
    env = make_env(cameras=["front", "left", "right"], width=128, height=128)
    observation = env.reset(seed=0, task="drawer-open")
    expert = make_expert(env)
"""

from __future__ import annotations

from vkt_core.configs import config_from_mapping
from vkt_envs.metaworld.env import CAMERAS, RIG, MetaWorldConfig, MetaWorldSuite
from vkt_envs.metaworld.expert import MetaWorldExpert
from vkt_envs.metaworld.tasks import SUITE, TASKS, SuiteTask
from vkt_envs.registry import Environment

__all__ = [
    "CAMERAS",
    "ENVIRONMENT",
    "RIG",
    "SUITE",
    "TASKS",
    "MetaWorldConfig",
    "MetaWorldExpert",
    "MetaWorldSuite",
    "SuiteTask",
    "make_env",
    "make_expert",
]


def make_env(**options) -> MetaWorldSuite:
    """The environment; options are `MetaWorldConfig` fields (cameras, width, height, max_steps, ...)."""
    return MetaWorldSuite(config_from_mapping(MetaWorldConfig, options, "metaworld options"))


def make_expert(env: MetaWorldSuite) -> MetaWorldExpert:
    return MetaWorldExpert(env)


# evaluated per task (evaluate_tasks)
ENVIRONMENT = Environment("metaworld", make_env, make_expert, MetaWorldConfig)
