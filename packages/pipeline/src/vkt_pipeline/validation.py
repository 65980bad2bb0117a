"""How params.yaml is checked (vkt_pipeline.params defines the sections): with vkt_core.configs, the one mechanism
every package's settings go through (known names with a did-you-mean, annotated types, the config class's own
checks), its errors named by their path in params.yaml (`params pretrain.train.lr: ...`). The section classes'
annotations that name torch-importing config classes are resolved here, on use.
"""

from __future__ import annotations

import typing
from collections.abc import Iterator
from contextlib import contextmanager
from typing import Any

from vkt_core import configs
from vkt_core.configs import ConfigError

if typing.TYPE_CHECKING:
    from vkt_train.config import TrainConfig


class ParamsError(ConfigError):
    """A setting of params.yaml (or of a profile) the pipeline refuses; the message names the file's path to it."""


@contextmanager
def params_errors() -> Iterator[None]:
    """Every ConfigError raised inside as a ParamsError, prefixed `params` (those that are one already pass)."""
    try:
        yield
    except ParamsError:
        raise
    except ConfigError as err:
        raise ParamsError(f"params {err}") from err


def known_fields(cls, raw: Any, path: str, required: tuple[str, ...] = ()) -> dict:
    return configs.known_fields(cls, raw, path, required, localns=section_types())


def build(cls, raw: Any, path: str, fixed: dict[str, tuple[Any, str]] | None = None):
    return configs.config_from_mapping(cls, raw, path, fixed, localns=section_types())


# validates params only: no stage's output depends on the imports below (tests/pipeline/test_dvc_contract.py)
def loss_backends() -> tuple[str, ...]:
    from vkt_model.config import LossBackend

    return typing.get_args(LossBackend)


# (a stage that uses one of these configs imports its package itself, and lists it in its deps)
# validates params only: no stage's output depends on the imports below (tests/pipeline/test_dvc_contract.py)
def config_classes() -> dict[str, type]:
    """The config dataclasses the sections become (imported on use: vkt_train and vkt_heads import torch)."""
    from vkt_baselines.image_free import ImageFreeConfig
    from vkt_data.augment import AugmentConfig
    from vkt_data.samples import SampleConfig
    from vkt_heads.policy import ExecutionConfig
    from vkt_train.config import TrainConfig

    return {
        "augment": AugmentConfig,
        "samples": SampleConfig,
        "image_free": ImageFreeConfig,
        "execution": ExecutionConfig,
        "train": TrainConfig,
    }


def section_types() -> dict[str, type]:
    """The names the sections' annotations use for the config classes (params imports them on use)."""
    return {c.__name__: c for c in config_classes().values()}


def train_section(raw: Any, path: str, seed: int) -> TrainConfig:
    """A vkt_train.TrainConfig section (pretrain.train, heads.train, openx.pretrain, openx.finetune)."""
    return build(config_classes()["train"], raw, path, {"seed": (seed, "the top-level seed sets it")})
