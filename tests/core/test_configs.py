"""The one way settings become config dataclasses (vkt_core.configs): params.yaml's sections, an environment's
options (tests/envs/test_registry.py) and controls.yaml's entries are each refused by the path of the setting that
is wrong, with what was expected; a valid mapping builds the class with YAML's lists as the tuples its fields are
annotated with."""

from __future__ import annotations

from dataclasses import dataclass

import pytest

from vkt_core.configs import ConfigError, config_from_mapping, known_fields


@dataclass(frozen=True)
class Camera:
    name: str
    size: tuple[int, int] = (64, 64)
    fovy: float = 55.0
    cameras: tuple[str, ...] = ("front",)

    def __post_init__(self) -> None:
        if self.fovy >= 180:
            raise ValueError(f"Camera.fovy must be below 180 degrees, got {self.fovy}")


@dataclass(frozen=True)
class Rig:
    camera: Camera = Camera("top")
    height: float = 1.0


def test_a_mapping_for_a_dataclass_field_is_built_as_one_and_named_by_its_path():
    rig = config_from_mapping(Rig, {"camera": {"name": "side", "size": [8, 8]}}, "rig")
    assert rig == Rig(Camera("side", (8, 8)))
    with pytest.raises(ConfigError, match=r"^rig\.camera\.fovy: expected a number, got 'wide'$"):
        config_from_mapping(Rig, {"camera": {"name": "side", "fovy": "wide"}}, "rig")
    with pytest.raises(ConfigError, match=r"^rig\.camera\.name: expected a value \(the field is required\)"):
        config_from_mapping(Rig, {"camera": {}}, "rig")


def test_a_valid_mapping_builds_the_class_with_lists_as_tuples():
    camera = config_from_mapping(Camera, {"name": "top", "size": [32, 48], "cameras": ["a", "b"]}, "camera")
    assert camera == Camera("top", (32, 48), 55.0, ("a", "b"))
    assert known_fields(Camera, {"name": "top", "fovy": 40}, "camera", ("name",)) == {"name": "top", "fovy": 40}


@pytest.mark.parametrize(
    "raw, message",
    [
        ({"name": "top", "fov": 40}, r"^camera\.fov: no such field; did you mean 'fovy'\? \(expected some of \["),
        ({"fovy": 40.0}, r"^camera\.name: expected a value \(the field is required\), got None$"),
        ({"name": "top", "size": [32]}, r"^camera\.size: expected a list of 2 integers, got \[32\]$"),
        ({"name": 7}, r"^camera\.name: expected a string, got 7$"),
        ({"name": "top", "fovy": "1e-3"}, r"YAML reads 1e-3 as a string: write 1\.0e-3\)$"),
        ({"name": "top", "fovy": "40"}, r"got '40' \(a string: write the number without quotes\)$"),
        ({"name": "top", "fovy": 1e39}, r"not finite in float32"),
        ({"name": "top", "fovy": 200.0}, r"^camera\.fovy must be below 180 degrees, got 200\.0$"),
        ([1, 2], r"^camera: expected a mapping of Camera fields, got \[1, 2\]$"),
    ],
)
def test_a_wrong_setting_is_named_by_its_path(raw, message):
    with pytest.raises(ConfigError, match=message):
        config_from_mapping(Camera, raw, "camera")


def test_a_field_the_caller_sets_is_refused_and_given():
    fixed = {"fovy": (90.0, "the lens sets it")}
    with pytest.raises(ConfigError, match=r"^camera\.fovy: expected no value \(the lens sets it\), got 40$"):
        config_from_mapping(Camera, {"name": "top", "fovy": 40}, "camera", fixed)
    assert config_from_mapping(Camera, {"name": "top"}, "camera", fixed).fovy == 90.0
