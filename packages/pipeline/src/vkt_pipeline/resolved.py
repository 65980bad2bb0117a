"""params.yaml as `vkt profile` writes it: every field of every section spelt out (`resolved`).

A profile sets some values; the config dataclasses' defaults and the model's presets hold the rest, and each stays
that value's one home. Writing them all out shows DVC and a reader every number that changes a result, and a
default changed in code changes no installed params.yaml until it is installed again.
"""

from __future__ import annotations

import dataclasses
import typing
from dataclasses import fields
from typing import Any

from vkt_pipeline.params import MODEL_FIXED, Params

if typing.TYPE_CHECKING:
    from vkt_model.config import VKTConfig


def resolved(params: Params) -> dict:
    """The parameters as `vkt profile` writes them into params.yaml: every field of every section's config class
    spelt out, the profile's value where it sets one, else the default of its dataclass or of the model's preset
    (their one home). So params.yaml, which DVC tracks, shows every number that changes a result, and a changed
    default in code changes no installed params.yaml's results. Fields the pipeline sets (a run's variant, the
    seed of a training section, the sizes samples sets) are left out, as `Params.parse` refuses them;
    `Params.parse(resolved(params))` is `params` again (but its raw). An environment's options and an import's
    are written as set: their defaults are the environment's and the importer's own."""
    raw = params.raw
    sections = {
        "profile": params.profile,
        "seed": params.seed,
        "device": params.device,
        "environments": {name: _plain(env) for name, env in params.environments.items()},
        "imports": {name: {"format": i.format, "source": i.source, **i.options} for name, i in params.imports.items()},
        "samples": {**_plain(params.samples, ("chain", "targets")), "targets": dict(params.targets)},
        "model": {"preset": raw["model"].get("preset", "default"), **_model_fields(params.model)},
        "pretrain": {
            "train": _plain(params.pretrain_train, ("seed",)),
            "augment": {env: _plain(config) for env, config in params.augment.items()},
            "mix_weights": dict(params.mix_weights),
            "runs": {name: _plain(run) for name, run in params.runs.items()},
        },
        "heads": {"train": _plain(params.head_train, ("seed",))},
        "policies": {name: _plain(policy) for name, policy in params.policies.items()},
        "execution": _plain(params.execution),
    }
    if params.image_free is not None:
        sections["image_free"] = {
            "model": _plain(params.image_free, ("horizon",)),
            "seeds": list(params.image_free_seeds),
            "train": _plain(params.image_free_train, ("seed",)),
        }
    if params.openx is not None:
        sections["openx"] = {
            **_plain(params.openx, ("pretrain", "finetune")),
            "pretrain": _plain(params.openx.pretrain, ("seed",)),
            "finetune": _plain(params.openx.finetune, ("seed",)),
        }
    return sections


def _model_fields(model: VKTConfig) -> dict:
    """The model's fields as params.yaml sets them: all but those each run or samples sets."""
    values = _plain(model, tuple(MODEL_FIXED))
    values["vision"] = {k: v for k, v in values["vision"].items() if k != "image_size"}  # samples.image_size
    return values


def _plain(value: Any, leave_out: tuple[str, ...] = ()) -> Any:
    """A config as YAML writes it: a dataclass a mapping of its fields (but `leave_out`), nested ones too, a tuple
    a list."""
    if dataclasses.is_dataclass(value):
        return {f.name: _plain(getattr(value, f.name)) for f in fields(value) if f.name not in leave_out}
    if isinstance(value, tuple | list):
        return [_plain(v) for v in value]
    if isinstance(value, dict):
        return {k: _plain(v) for k, v in value.items()}
    return value
