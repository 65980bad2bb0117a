"""How a mapping of settings becomes a config dataclass, the one way every package checks its settings (params.yaml's
sections, an environment's options, controls.yaml's entries): every key a field, with a did-you-mean for a
misspelt one; every value of the type its field is annotated with, a YAML trap named (`1e-3` is a string to
YAML); then the class built and its own errors given the setting's path.

    config_from_mapping(AlohaConfig, {"widht": 64}, "aloha options")
    # ConfigError: aloha options.widht: no such field; did you mean 'width'? (expected some of [...])

Each error is a ConfigError whose message starts with the path of the setting it names. A caller that reads a
file says which one: the pipeline's ParamsError is this error, prefixed `params`.
"""

from __future__ import annotations

import math
import re
import types
import typing
from collections.abc import Mapping
from dataclasses import MISSING, fields, is_dataclass
from typing import Any

from vkt_core.names import did_you_mean


class ConfigError(ValueError):
    """A setting that is unknown, of the wrong type, or refused by its config class; the message names its path."""


def require(ok: bool, path: str, expected: str, value: Any) -> None:
    if not ok:
        raise ConfigError(f"{path}: expected {expected}, got {value!r}")


def positive_integers(values: Mapping, names: tuple[str, ...], path: str, optional: bool = False) -> None:
    """Each of `names` in `values` is a positive integer (or, when `optional`, null: the default applies)."""
    for name in names:
        if name in values and not (optional and values[name] is None):
            value = values[name]
            ok = isinstance(value, int) and not isinstance(value, bool) and value > 0
            require(ok, f"{path}.{name}", "a positive integer" + (" or null" if optional else ""), value)


def unknown_keys(raw: Mapping, known: list[str], path: str) -> None:
    for key in raw:
        if key not in known:
            name = f"{path}.{key}" if path else str(key)  # path "": a file's top level
            raise ConfigError(f"{name}: no such field{did_you_mean(key, known)} (expected some of {known})")


def known_fields(cls, raw: Any, path: str, required: tuple[str, ...] = (), localns: Mapping | None = None) -> dict:
    """`raw`, checked as fields of the dataclass `cls` (names, `required` ones present, types), not built."""
    require(isinstance(raw, dict), path, "a mapping", raw)
    unknown_keys(raw, [f.name for f in fields(cls)], path)
    for key in required:
        require(key in raw, f"{path}.{key}", "a value (the field is required)", None)
    check_types(cls, raw, path, localns)
    return raw


def config_from_mapping(
    cls, raw: Any, path: str, fixed: Mapping[str, tuple[Any, str]] | None = None, localns: Mapping | None = None
):
    """`raw`, fields of the config dataclass `cls` at `path`, as a `cls`: known names (the `fixed` ones, name ->
    (value, what sets it), are the caller's to set and refused here), each field without a default given, values
    of their annotated types, then whatever `cls` checks itself (a YAML list becomes the tuple a field is annotated
    with, a mapping the dataclass). `localns` resolves annotations that name classes their module imports only for
    type checking."""
    fixed = fixed or {}
    raw = {} if raw is None else raw
    require(isinstance(raw, dict), path, f"a mapping of {cls.__name__} fields", raw)
    for key, (_, why) in fixed.items():
        require(key not in raw, f"{path}.{key}", f"no value ({why})", raw.get(key))
    unknown_keys(raw, [f.name for f in fields(cls) if f.name not in fixed], path)
    for f in fields(cls):
        needed = f.default is MISSING and f.default_factory is MISSING and f.name not in fixed
        require(f.name in raw or not needed, f"{path}.{f.name}", "a value (the field is required)", None)
    check_types(cls, raw, path, localns)
    hints = typing.get_type_hints(cls, localns=localns)
    values = {k: _field_value(hints[k], v, f"{path}.{k}", localns) for k, v in raw.items()}
    try:
        return cls(**values, **{key: value for key, (value, _) in fixed.items()})
    except (ValueError, TypeError) as err:
        raise named(err, {cls.__name__: path}) from err


def _field_value(annotation: Any, value: Any, path: str, localns: Mapping | None) -> Any:
    """A checked value as its field takes it: a mapping for a dataclass field built as one, a list as a tuple."""
    if is_dataclass(annotation) and isinstance(value, dict):
        return config_from_mapping(annotation, value, path, localns=localns)
    return tuple(value) if typing.get_origin(annotation) is tuple else value


def named(err: Exception, owners: Mapping[str, str]) -> ConfigError:
    """A config class's own error (`TrainConfig.lr must ...`) with its setting's path (`pretrain.train.lr ...`)."""
    message = str(err)
    for owner, path in owners.items():
        message = re.sub(rf"\b{owner}\b(?=[.:])", path, message)
    if any(message.startswith(path) for path in owners.values()):
        return ConfigError(message)
    return ConfigError(f"{next(iter(owners.values()))}: {message}")


def check_types(cls, raw: Mapping, path: str, localns: Mapping | None = None) -> None:
    """Each value of `raw` against the annotation of the field of `cls` it sets; nested dataclasses recursively."""
    hints = typing.get_type_hints(cls, localns=localns)
    for key, value in raw.items():
        annotation = hints.get(key, Any)
        if is_dataclass(annotation) and isinstance(value, dict):
            unknown_keys(value, [f.name for f in fields(annotation)], f"{path}.{key}")
            check_types(annotation, value, f"{path}.{key}", localns)
        else:
            check_value(value, annotation, f"{path}.{key}")


def check_value(value: Any, annotation: Any, path: str) -> None:
    if not _conforms(value, annotation):
        raise ConfigError(f"{path}: expected {_describe(annotation)}, got {value!r}{_hint(value)}")


# --- types: a value against an annotation, and what a value of one looks like in YAML ---------------------------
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
    mantissa, exponent = match.groups()
    # YAML 1.1 reads an integer, or a float with a point (and a signed exponent, if any), as a number
    if exponent is None or ("." in mantissa and exponent[1] in "+-"):
        return " (a string: write the number without quotes)"
    mantissa = mantissa if "." in mantissa else f"{mantissa}.0"
    sign = "" if exponent[1] in "+-" else "+"
    return f" (YAML reads {value.strip()} as a string: write {mantissa}{exponent[0]}{sign}{exponent[1:]})"
