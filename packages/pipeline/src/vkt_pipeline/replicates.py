"""The training-seed axis: `seeds: [s0, s1, ...]` on a pretraining run trains it once per seed.

The run keeps its name and trains with s0; each further seed s adds a replicate `<run>-seed<s>`, the same run with
`seed: s`. Every policy on the run is fitted on each replicate too (`<policy>-seed<s>`, its backbone the
replicate), unless the policy narrows them with `seeds:` of its own (a subset of its run's: an ablation fitted on
one seed). Replicates differ in their seed alone, so the tables pool them into one cell (aggregate's
`train_seed`); the image-free reference takes the same axis, `image_free.seeds`.

`Params.parse` expands the axis before it reads the runs and policies, and params.yaml (which DVC reads) holds the
expansion: every replicate as a run and a policy of its own, after those written, in their order.

    pretrain: {runs: {vkt_general: {variant: vkt, envs: [aloha], seeds: [0, 1]}}}
    policies: {vkt_general-aloha: {backbone: vkt_general, env: aloha}}
    # -> runs vkt_general (seed 0) and vkt_general-seed1 (seed 1); policies vkt_general-aloha, vkt_general-aloha-seed1
"""

from __future__ import annotations

from typing import Any

from vkt_core.configs import require
from vkt_pipeline.validation import ParamsError

SEEDS = "seeds"


def _seeds(raw: Any, path: str) -> list[int]:
    ok = isinstance(raw, list) and raw and all(type(s) is int and s >= 0 for s in raw) and len(set(raw)) == len(raw)
    require(ok, path, "a list of distinct integers >= 0 (the training seeds)", raw)
    return raw


def expand_seeds(runs: dict, policies: dict, seed: int) -> tuple[dict, dict]:
    """pretrain.runs and policies with each `seeds:` expanded into replicates (`seed`: the profile's, which a run
    whose first seed it is trains with by default, so it is not written out)."""
    expanded, replicas, further = {}, {}, {}
    for name, run in runs.items():
        if not (isinstance(run, dict) and SEEDS in run):
            expanded[name] = run
            continue
        path = f"pretrain.runs.{name}"
        first, *more = _seeds(run[SEEDS], f"{path}.{SEEDS}")
        require("seed" not in run, f"{path}.seed", f"no seed beside {SEEDS} (the first of them is the run's)", run)
        body = {k: v for k, v in run.items() if k != SEEDS}
        expanded[name] = body if first == seed else {**body, "seed": first}
        replicas |= {f"{name}-seed{s}": {**body, "seed": s} for s in more}
        further[name] = [first, *more]
    fitted, fitted_replicas = {}, {}
    for name, policy in policies.items():
        backbone = policy.get("backbone") if isinstance(policy, dict) else None
        if backbone not in further:
            require(not (isinstance(policy, dict) and SEEDS in policy), f"policies.{name}.{SEEDS}",
                    f"none: its backbone {backbone!r} has no {SEEDS}", policy)  # fmt: skip
            fitted[name] = policy
            continue
        wanted = _seeds(policy[SEEDS], f"policies.{name}.{SEEDS}") if SEEDS in policy else further[backbone]
        outside = [s for s in wanted if s not in further[backbone]]
        require(not outside, f"policies.{name}.{SEEDS}", f"some of its backbone's seeds {further[backbone]}", wanted)
        require(wanted[0] == further[backbone][0], f"policies.{name}.{SEEDS}",
                f"the backbone's first seed {further[backbone][0]} first (the policy's own name is fitted on it)",
                wanted)  # fmt: skip
        body = {k: v for k, v in policy.items() if k != SEEDS}
        fitted[name] = body
        fitted_replicas |= {f"{name}-seed{s}": {**body, "backbone": f"{backbone}-seed{s}"} for s in wanted[1:]}
    for kind, written, derived in (("pretrain.runs", runs, replicas), ("policies", policies, fitted_replicas)):
        clash = sorted(set(written) & set(derived))
        if clash:
            raise ParamsError(f"params {kind}.{clash[0]}: a replicate {SEEDS} derives has this name already")
    return {**expanded, **replicas}, {**fitted, **fitted_replicas}
