"""The params.yaml `vkt profile` writes spells out every setting: each field of each section's config class (the
trainer's, the model's and its preset's, the samples', the augmentation's, ...) with the value the profile
resolves to, so DVC and a reader see every number that changes a result, and the stages build their configs from
what the file says, not from a default in code."""

from __future__ import annotations

from dataclasses import fields, is_dataclass, replace
from pathlib import Path

import pytest
import yaml

from vkt_pipeline.params import Params
from vkt_pipeline.profiles import load_params, render_profile
from vkt_pipeline.stages.pretrain import model_config, train_config
from vkt_train.config import TrainConfig

ROOT = Path(__file__).resolve().parents[2]
PROFILES = sorted(p.stem for p in (ROOT / "experiments").glob("*.yaml"))
SET_BY_THE_PIPELINE = {  # a section's fields that the pipeline sets, which params.yaml must not hold
    "train": {"seed"},  # the top-level seed, or a run's
    "model": {"variant", "horizon", "n_points", "action_dims"},  # each run and samples
    "model.vision": {"image_size"},  # samples.image_size
    "samples": {"chain"},  # each run's
    "image_free.model": {"horizon"},  # samples.horizon
}
PER_DATASET = {"samples": "targets"}  # a field written as a mapping dataset -> value (checked on its own)


def written(name: str) -> dict:
    return yaml.safe_load(render_profile(name, ROOT))


def sections(params: Params) -> list[tuple[str, object]]:
    """(the path of a section in params.yaml, the config dataclass the profile's parameters build there)."""
    found = [
        ("pretrain.train", params.pretrain_train),
        ("heads.train", params.head_train),
        ("samples", params.samples),
        ("model", params.model),
        ("execution", params.execution),
        *((f"pretrain.augment.{env}", config) for env, config in params.augment.items()),
        *((f"pretrain.runs.{name}", run) for name, run in params.runs.items()),
        *((f"policies.{name}", policy) for name, policy in params.policies.items()),
        *((f"environments.{name}", env) for name, env in params.environments.items()),
    ]
    if params.image_free is not None:
        found += [("image_free.model", params.image_free), ("image_free.train", params.image_free_train)]
    if params.openx is not None:
        found.append(("openx", params.openx))  # its datasets and its two training sections too
    return found


def kind_of(config: object, path: str) -> str:
    """The key of SET_BY_THE_PIPELINE for a config at `path`: "train" for every training section."""
    return "train" if isinstance(config, TrainConfig) else path


def missing(config: object, raw: object, path: str, kind: str) -> list[str]:
    """The fields of `config` (nested ones field by field) that `raw` lacks or holds with another value."""
    if not isinstance(raw, dict):
        return [f"{path} (no mapping)"]
    wrong = []
    for f in fields(config):
        if f.name in SET_BY_THE_PIPELINE.get(kind, ()):
            assert f.name not in raw, f"{path}.{f.name}: the pipeline sets it, params.yaml must not"
            continue
        if PER_DATASET.get(kind) == f.name:
            continue
        value, where = getattr(config, f.name), f"{path}.{f.name}"
        if is_dataclass(value):
            wrong += missing(value, raw.get(f.name), where, kind_of(value, f"{kind}.{f.name}"))
        elif isinstance(value, dict) and value and all(is_dataclass(v) for v in value.values()):
            entries = raw.get(f.name) if isinstance(raw.get(f.name), dict) else {}
            wrong += [w for k, v in value.items() for w in missing(v, entries.get(k), f"{where}.{k}", where)]
        elif f.name not in raw:
            wrong.append(f"{where} (absent)")
        elif (tuple(raw[f.name]) if isinstance(value, tuple) else raw[f.name]) != value:
            wrong.append(f"{where} ({raw[f.name]!r}, the profile resolves to {value!r})")
    return wrong


@pytest.mark.parametrize("name", PROFILES)
def test_every_field_of_every_section_is_written_with_its_value(name):
    params, raw = load_params(ROOT / "experiments" / f"{name}.yaml"), written(name)
    checked = sections(params)
    assert {"pretrain.train", "heads.train", "model"} <= {path for path, _ in checked}
    wrong = []
    for path, config in checked:
        section = raw
        for key in path.split("."):
            section = section.get(key) if isinstance(section, dict) else None
        wrong += missing(config, section, path, kind_of(config, path))
    assert not wrong, f"params.yaml of {name} does not spell out {wrong}"
    assert raw["samples"]["targets"] == params.targets  # every dataset's, the "stride" of those not named
    assert raw["pretrain"]["mix_weights"] == params.mix_weights
    assert raw["model"]["preset"] == params.raw["model"].get("preset", "default")


@pytest.mark.parametrize("name", PROFILES)
def test_the_written_params_parse_back_to_the_profile_s(name):
    profile = load_params(ROOT / "experiments" / f"{name}.yaml")
    assert replace(Params.parse(written(name)), raw={}) == replace(profile, raw={})


def test_the_paper_preset_s_widths_are_written_out():
    model = written("paper")["model"]
    assert model["preset"] == "paper" and (model["dim"], model["depth"], model["mlp_dim"]) == (512, 8, 1536)
    assert model["vision"]["pretrained"] == "openai/clip-vit-base-patch16" and model["vision"]["width"] == 768
    assert model["loss"]["backend"] == "sinkhorn"


def test_a_value_changed_in_params_yaml_changes_the_config_the_stage_builds():
    raw = written("default")
    changes = {
        ("pretrain", "train"): {
            "weight_decay": 0.05,
            "min_lr": 1e-5,
            "grad_clip": None,
            "bf16": False,
            "accumulate": 2,
        },
        ("heads", "train"): {"weight_decay": 0.02, "grad_clip": 0.5},
        ("model",): {"dim": 96, "heads": 2, "point_head_hidden": 64},
        ("model", "vision"): {"width": 96, "lora_rank": 4},
        ("model", "loss"): {"sinkhorn_blur": 0.1},
    }
    for path, values in changes.items():
        section = raw
        for key in path:
            section = section[key]
        assert set(values) <= set(section)  # an edit of a value the file holds, not a key it adds
        section.update(values)
    params = Params.parse(raw)
    pretraining = train_config(params.pretrain_train, params.training_seed("vkt_general"))
    assert (pretraining.weight_decay, pretraining.min_lr, pretraining.grad_clip) == (0.05, 1e-5, None)
    assert (pretraining.bf16, pretraining.accumulate) == (False, 2)
    heads = train_config(params.head_train, 0)
    assert (heads.weight_decay, heads.grad_clip) == (0.02, 0.5)
    model = model_config(params, params.runs["vkt_general"], [])
    assert (model.dim, model.heads, model.point_head_hidden) == (96, 2, 64)
    assert (model.vision.width, model.vision.lora_rank, model.loss.sinkhorn_blur) == (96, 4, 0.1)
