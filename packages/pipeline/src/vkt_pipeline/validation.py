"""How a params section is checked (vkt_pipeline.params defines the sections): every key known, with a
did-you-mean for a misspelt one; every value of the type its dataclass field is annotated with, a YAML trap
named (`1e-3` is a string to YAML); then the config class built, its own errors given the params path. Each error
is a ParamsError that names the field by its path in the file and says what was expected.
"""

from __future__ import annotations

import math
import re
import types
import typing
from collections.abc import Mapping
from dataclasses import fields, is_dataclass
from typing import Any

import yaml

from vkt_core.names import did_you_mean

if typing.TYPE_CHECKING:
    from vkt_train.config import TrainConfig


class ParamsError(ValueError):
    pass


def require(ok: bool, path: str, expected: str, value: Any) -> None:
    if not ok:
        raise ParamsError(f"params {path}: expected {expected}, got {value!r}")


def positive_integers(values: dict, names: tuple[str, ...], path: str, optional: bool = False) -> None:
    """Each of `names` in `values` is a positive integer (or, when `optional`, null: the default applies)."""
    for name in names:
        if name in values and not (optional and values[name] is None):
            value = values[name]
            ok = isinstance(value, int) and not isinstance(value, bool) and value > 0
            require(ok, f"{path}.{name}", "a positive integer" + (" or null" if optional else ""), value)


def unknown_keys(raw: dict, known: list[str], path: str) -> None:
    for key in raw:
        if key not in known:
            hint = did_you_mean(key, known)
            name = f"{path}.{key}" if path else key  # path "": the file's top level
            raise ParamsError(f"params {name}: no such field{hint} (expected some of {known})")


def known_fields(cls, raw: Any, path: str, required: tuple[str, ...] = ()) -> dict:
    require(isinstance(raw, dict), path, "a mapping", raw)
    unknown_keys(raw, [f.name for f in fields(cls)], path)
    for key in required:
        require(key in raw, f"{path}.{key}", "a value (the field is required)", None)
    check_types(cls, raw, path)
    return raw


# --- types: every value against the annotation of the dataclass field it sets -----------------------------------
FLOAT32_MAX = 3.4028234663852886e38
_NUMBER_STRING = re.compile(r"\s*([+-]?(?:\d+\.?\d*|\.\d+))([eE][+-]?\d+)?\s*")


def _describe(annotation: Any) -> str:
    """What a value of `annotation` looks like in YAML, for an error message."""
    origin, args = typing.get_origin(annotation), typing.get_args(annotation)
    if annotation is type(None):
        return "null"
    if origin in (typing.Union, types.UnionType):
        return " or ".join(_describe(a) for a in args)
    if origin is typing.Literal:
        return f"one of {args}"
    if origin is tuple:
        if len(args) == 2 and args[1] is Ellipsis:
            return f"a list of {_plural(args[0])}"
        return f"a list of {len(args)} {_plural(args[0])}" if len(set(args)) == 1 else "a list"
    if list in (origin, annotation):
        return "a list"
    if origin in (dict, Mapping) and args:
        return f"a mapping of {_plural(args[0])} to {_plural(args[1])}"
    if dict in (origin, annotation) or is_dataclass(annotation):
        return "a mapping"
    return {bool: "true or false", int: "an integer", float: "a number", str: "a string"}.get(annotation, "a value")


def _plural(annotation: Any) -> str:
    return {bool: "true or false values", int: "integers", float: "numbers", str: "strings"}.get(annotation, "values")


def _conforms(value: Any, annotation: Any) -> bool:
    origin, args = typing.get_origin(annotation), typing.get_args(annotation)
    if annotation is Any:
        return True
    if annotation is type(None):
        return value is None
    if origin in (typing.Union, types.UnionType):
        return any(_conforms(value, a) for a in args)
    if origin is typing.Literal:
        return value in args
    if origin is tuple:
        if not isinstance(value, list | tuple):
            return False
        if len(args) == 2 and args[1] is Ellipsis:
            return all(_conforms(v, args[0]) for v in value)
        return len(value) == len(args) and all(_conforms(v, a) for v, a in zip(value, args, strict=True))
    if list in (origin, annotation):
        return isinstance(value, list)
    if origin in (dict, Mapping) and args:
        items = value.items() if isinstance(value, dict) else None
        return items is not None and all(_conforms(k, args[0]) and _conforms(v, args[1]) for k, v in items)
    if dict in (origin, annotation) or is_dataclass(annotation):
        return isinstance(value, dict)
    if annotation is bool:
        return isinstance(value, bool)
    if annotation is int:
        return isinstance(value, int) and not isinstance(value, bool)
    if annotation is float:  # an integer is a number too; NaN, infinity and what float32 cannot hold are no setting
        return isinstance(value, int | float) and not isinstance(value, bool) and _float32(value)
    if annotation is str:
        return isinstance(value, str)
    return True  # an annotation this check does not know: the dataclass's own validation decides


def _float32(value: int | float) -> bool:
    """Whether a number is finite in float32, as the models and optimizers compute with it."""
    return math.isfinite(value) and abs(value) <= FLOAT32_MAX


def _hint(value: Any) -> str:
    """Why a value YAML read as a string may look like a number to its author, or why a number is none."""
    if isinstance(value, float) and not _float32(value):
        return f" (not finite in float32, whose largest is {FLOAT32_MAX:.4g})"
    match = _NUMBER_STRING.fullmatch(value) if isinstance(value, str) else None
    if match is None:
        return ""
    if not isinstance(yaml.safe_load(value), str):  # a number once unquoted
        return " (a string: write the number without quotes)"
    mantissa, exponent = match.groups()  # YAML 1.1 floats need a point and a signed exponent
    mantissa = mantissa if "." in mantissa else f"{mantissa}.0"
    sign = "" if exponent[1] in "+-" else "+"
    return f" (YAML reads {value.strip()} as a string: write {mantissa}{exponent[0]}{sign}{exponent[1:]})"


def check_value(value: Any, annotation: Any, path: str) -> None:
    if not _conforms(value, annotation):
        raise ParamsError(f"params {path}: expected {_describe(annotation)}, got {value!r}{_hint(value)}")


def check_types(cls, raw: dict, path: str) -> None:
    """Each value of `raw` against the annotation of the field of `cls` it sets; nested dataclasses recursively."""
    hints = field_types(cls)
    for key, value in raw.items():
        annotation = hints.get(key, Any)
        if is_dataclass(annotation) and isinstance(value, dict):
            unknown_keys(value, [f.name for f in fields(annotation)], f"{path}.{key}")
            check_types(annotation, value, f"{path}.{key}")
        else:
            check_value(value, annotation, f"{path}.{key}")


def named(err: Exception, owners: dict[str, str]) -> ParamsError:
    """A config class's own error (`TrainConfig.lr must ...`) with its params path (`params pretrain.train.lr ...`)."""
    message = str(err)
    for owner, path in owners.items():
        message = re.sub(rf"\b{owner}\b(?=[.:])", path, message)
    if any(message.startswith(path) for path in owners.values()):
        return ParamsError(f"params {message}")
    return ParamsError(f"params {next(iter(owners.values()))}: {message}")


def build(cls, raw: Any, path: str, fixed: dict[str, tuple[Any, str]] | None = None):
    """`raw`, fields of the config dataclass `cls` at params `path`, as a `cls`: known names (the `fixed` ones,
    name -> (value, what sets it), are the pipeline's to set and refused here), values of their annotated types,
    then whatever `cls` checks itself (a YAML list becomes the tuple a field is annotated with)."""
    fixed = fixed or {}
    raw = {} if raw is None else raw
    require(isinstance(raw, dict), path, f"a mapping of {cls.__name__} fields", raw)
    for key, (_, why) in fixed.items():
        require(key not in raw, f"{path}.{key}", f"no value ({why})", raw.get(key))
    unknown_keys(raw, [f.name for f in fields(cls) if f.name not in fixed], path)
    check_types(cls, raw, path)
    hints = field_types(cls)
    values = {k: tuple(v) if typing.get_origin(hints[k]) is tuple else v for k, v in raw.items()}
    try:
        return cls(**values, **{key: value for key, (value, _) in fixed.items()})
    except (ValueError, TypeError) as err:
        raise named(err, {cls.__name__: path}) from err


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


def field_types(cls) -> dict[str, Any]:
    """The field annotations of `cls`, the config classes of the sections resolved (params imports them on use)."""
    return typing.get_type_hints(cls, localns={c.__name__: c for c in config_classes().values()})


def train_section(raw: Any, path: str, seed: int) -> TrainConfig:
    """A vkt_train.TrainConfig section (pretrain.train, heads.train, openx.pretrain, openx.finetune)."""
    return build(config_classes()["train"], raw, path, {"seed": (seed, "the top-level seed sets it")})
