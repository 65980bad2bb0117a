"""The names of the held-out metrics in results.csv and episodes.csv (`vkt_pipeline.held_out` measures them, the
aggregate stage writes them, the offline tables read them). A light module: reading the names imports no network."""

from __future__ import annotations

HELD_OUT = "held_out"  # the prefix of every held-out metric
ACTION_L1 = f"{HELD_OUT}_action_l1"  # every policy: action L1 in the environment's z units
CHAIN_EMD = f"{HELD_OUT}_chain_emd"  # every VKT backbone: the mean over forecast steps; per step: chain_emd_step(t)


def chain_emd_step(t: int) -> str:
    """The metric of the forecast chains' EMD at forecast step t (0-based)."""
    return f"{CHAIN_EMD}_step_{t}"


def curve(metric: str, env: str | None = None) -> str:
    """The key of a held-out error in a training run's metrics.json (its learning curve): `metric`, per
    environment for a pretraining run (several environments: one curve each)."""
    return metric if env is None else f"{metric}_{env}"
