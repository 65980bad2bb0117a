"""Environments by name. Each environment package exposes `make_env(**options) -> Env` and
`make_expert(env) -> Policy`; they are imported only when asked for, so naming one never loads the others'
simulators."""

from __future__ import annotations

import difflib
import importlib
from typing import Any

from vkt_envs.protocols import Env, Policy

ENVIRONMENTS = {
    "aloha": "vkt_envs.aloha",  # gym-aloha cube transfer (MuJoCo), the paper's own environment
    "metaworld": "vkt_envs.metaworld",  # 17 Meta-World tasks under the RLBench protocol (MuJoCo)
    "calvin": "vkt_envs.calvin",  # Calvin-protocol tabletop, Franka Panda (PyBullet)
    "kuka": "vkt_envs.kuka",  # Kuka iiwa pick-and-place (PyBullet)
}


def environment_module(name: str):
    if name not in ENVIRONMENTS:
        close = difflib.get_close_matches(name, list(ENVIRONMENTS), n=2)
        hint = f"; did you mean {', '.join(map(repr, close))}?" if close else ""
        raise ValueError(f"unknown environment {name!r}{hint} (known: {', '.join(ENVIRONMENTS)})")
    return importlib.import_module(ENVIRONMENTS[name])


def make_env(name: str, **options: Any) -> Env:
    return environment_module(name).make_env(**options)


def make_expert(name: str, env: Env) -> Policy:
    return environment_module(name).make_expert(env)
