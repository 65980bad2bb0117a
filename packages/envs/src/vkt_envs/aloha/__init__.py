"""ALOHA sim cube transfer (gym-aloha `AlohaTransferCube-v0`, MuJoCo), the paper's own environment.

env     AlohaTransferCube: 14 absolute joint actions at 50 Hz, 400 steps, success = reward 4, only the requested
        cameras rendered (top by default), shadows off
expert  ScriptedTransferExpert: ACT-style end-effector waypoints on the mocap variant, replayed as joint actions

    from vkt_envs.aloha import make_env, make_expert
    env = make_env(cameras=["top"], width=160, height=120)
    observation = env.reset(seed=0)
    expert = make_expert(env)
"""

from __future__ import annotations

from vkt_core.configs import config_from_mapping
from vkt_envs.aloha.env import CAMERAS, AlohaConfig, AlohaTransferCube
from vkt_envs.aloha.expert import ScriptedTransferExpert
from vkt_envs.registry import Environment

__all__ = [
    "CAMERAS",
    "ENVIRONMENT",
    "AlohaConfig",
    "AlohaTransferCube",
    "ScriptedTransferExpert",
    "make_env",
    "make_expert",
]


def make_env(**options) -> AlohaTransferCube:
    """The environment; options are `AlohaConfig` fields (cameras, width, height, max_steps, ...)."""
    return AlohaTransferCube(config_from_mapping(AlohaConfig, options, "aloha options"))


def make_expert(env: AlohaTransferCube) -> ScriptedTransferExpert:
    return ScriptedTransferExpert(env)


# evaluated per task (evaluate_tasks)
ENVIRONMENT = Environment("aloha", make_env, make_expert, AlohaConfig)
