"""Robots as data entries: one YAML file per robot in `vkt_chain/robots/`, or any YAML file of the same shape.

A spec names the model file (`package:relative/path` for files that ship inside an installed package, or a
path relative to the YAML file), where the chain starts and ends, extra frames such as fingertips, an optional
explicit edge list that overrides the derived chain, a home posture, the gallery view, further named look-at
cameras (a benchmark's own camera, in the robot's base frame) and, for a `.xacro` model, the values of its
`<xacro:arg>`s. Nothing per robot is code: a new URDF, xacro or MJCF needs only a new YAML file.
"""

from __future__ import annotations

import functools
import importlib.util
from dataclasses import dataclass, field, fields
from pathlib import Path
from typing import Any

import numpy as np
import yaml

from vkt_chain.chain import KinematicChain, derive_chain, end_effector_chain
from vkt_chain.robot import ExtraFrame, RobotModel
from vkt_core.names import did_you_mean

ROBOTS_DIR = Path(__file__).parent / "robots"
CHAIN_VARIANTS = ("full", "end_effector")


@dataclass(frozen=True)
class GalleryView:
    """How the gallery looks at the robot: a named camera of an MJCF scene, or a look-at camera."""

    camera: str | None = None
    eye: tuple[float, float, float] = (1.2, 1.0, 1.0)
    target: tuple[float, float, float] = (0.0, 0.0, 0.4)
    up: tuple[float, float, float] = (0.0, 0.0, 1.0)  # the look-at camera's up vector (PyBullet's computeViewMatrix)
    fovy: float = 50.0
    width: int = 320
    height: int = 240


@dataclass(frozen=True, eq=False)  # compared and hashed by identity: the loaded model is cached per spec
class RobotSpec:
    name: str
    model: str
    description: str = ""
    root_bodies: tuple[str, ...] | None = None  # MJCF only: the robot's bodies in a scene file
    xacro_args: dict[str, str] = field(default_factory=dict)  # xacro only: name -> value of its <xacro:arg>s
    bases: tuple[str, ...] = ()  # where the chain starts (one per arm); default: the model's root frame
    end_effectors: tuple[str, ...] = ()
    tips: tuple[str, ...] = ()  # end effector and finger tips; default: every leaf of the tree
    extra_frames: dict[str, ExtraFrame] = field(default_factory=dict)
    edges: tuple[tuple[str, str], ...] | None = None  # explicit chain, overriding the derived one
    home: dict[str, float] = field(default_factory=dict)  # joint positions for the gallery; others mid-range
    gallery: GalleryView = GalleryView()
    cameras: dict[str, GalleryView] = field(default_factory=dict)  # named look-at views (URDF scenes)
    spec_file: Path | None = None

    @property
    def model_path(self) -> Path:
        return resolve_resource(self.model, self.spec_file.parent if self.spec_file else Path.cwd())

    def load_model(self) -> RobotModel:
        return _load_model(self)

    def home_posture(self) -> np.ndarray:
        """Joint positions (J,): the spec's `home` values, the middle of the joint range elsewhere."""
        robot = self.load_model()
        middle = dict(zip(robot.joint_names, robot.joint_limits.mean(axis=1), strict=True))
        return robot.joint_vector(middle | self.home)

    def chain(self, variant: str = "full") -> KinematicChain:
        robot = self.load_model()
        if variant == "full":
            if self.edges:
                return KinematicChain(robot, self.edges, "full")
            return derive_chain(robot, self.tips or None, self.bases or None)
        if variant == "end_effector":
            if not self.end_effectors:
                raise ValueError(f"robot {self.name!r}: the end-effector chain needs end_effectors in its spec")
            return end_effector_chain(robot, self.end_effectors, self.tips)
        raise ValueError(f"unknown chain variant {variant!r}; expected one of {CHAIN_VARIANTS}")


@functools.cache
def _load_model(spec: RobotSpec) -> RobotModel:
    roots = list(spec.root_bodies) if spec.root_bodies else None
    return RobotModel.from_file(spec.model_path, spec.name, spec.extra_frames, roots, spec.xacro_args)


def robot_names() -> list[str]:
    """The robots that ship with vkt_chain."""
    return sorted(p.stem for p in ROBOTS_DIR.glob("*.yaml"))


@functools.cache
def load_robot_spec(name_or_path: str | Path) -> RobotSpec:
    """A shipped robot by name (see `robot_names()`), a spec YAML file by path, or one inside an installed
    package (`vkt_envs:kuka/assets/iiwa_wsg50.yaml`), which stays valid wherever the package is installed."""
    path = Path(name_or_path)
    if path.suffix in (".yaml", ".yml") and ":" in str(name_or_path):
        path = resolve_resource(str(name_or_path), Path.cwd())
    if path.suffix not in (".yaml", ".yml"):
        path = ROBOTS_DIR / f"{name_or_path}.yaml"
        if not path.is_file():
            hint = did_you_mean(name_or_path, robot_names(), n=3)
            raise ValueError(f"unknown robot {str(name_or_path)!r}{hint} (known: {', '.join(robot_names())})")
    if not path.is_file():
        raise FileNotFoundError(f"robot spec not found: {path}")
    try:
        raw = yaml.safe_load(path.read_text())
    except yaml.YAMLError as err:
        raise ValueError(f"robot spec {path}: not valid YAML: {err}") from err
    return parse_robot_spec(raw, path)


def parse_robot_spec(raw: Any, path: Path) -> RobotSpec:
    if not isinstance(raw, dict):
        raise ValueError(f"robot spec {path}: expected a mapping of fields, got {type(raw).__name__}")
    known = {f.name for f in fields(RobotSpec)} - {"spec_file"}
    unknown = sorted(set(raw) - known)
    if unknown:
        raise ValueError(f"robot spec {path}: unknown fields {unknown}; expected some of {sorted(known)}")
    for required in ("name", "model"):
        if not isinstance(raw.get(required), str):
            raise ValueError(f"robot spec {path}: field {required!r} must be a string")
    try:
        extra = {
            name: ExtraFrame(str(e["parent"]), tuple(float(x) for x in e["offset"]))
            for name, e in (raw.get("extra_frames") or {}).items()
        }
        gallery = GalleryView(**(raw.get("gallery") or {}))
        cameras = {str(name): GalleryView(**view) for name, view in (raw.get("cameras") or {}).items()}
        edges = raw.get("edges")
        return RobotSpec(
            name=raw["name"],
            model=raw["model"],
            description=raw.get("description", ""),
            root_bodies=tuple(raw["root_bodies"]) if raw.get("root_bodies") else None,
            xacro_args={str(k): _xacro_value(k, v) for k, v in (raw.get("xacro_args") or {}).items()},
            bases=tuple(raw.get("bases") or ()),
            end_effectors=tuple(raw.get("end_effectors") or ()),
            tips=tuple(raw.get("tips") or ()),
            extra_frames=extra,
            edges=tuple((str(a), str(b)) for a, b in edges) if edges else None,
            home={str(k): float(v) for k, v in (raw.get("home") or {}).items()},
            gallery=gallery,
            cameras=cameras,
            spec_file=path,
        )
    except (KeyError, TypeError, ValueError) as err:
        raise ValueError(f"robot spec {path}: malformed field: {err}") from err


def _xacro_value(name: Any, value: Any) -> str:
    """A xacro argument as xacro reads it from a command line: text, with YAML's booleans as true/false."""
    if isinstance(value, bool):
        return str(value).lower()
    if isinstance(value, str | int | float):
        return str(value)
    raise ValueError(f"xacro_args {name!r} must be a string, a number or a boolean, got {type(value).__name__}")


def resolve_resource(resource: str, relative_to: Path) -> Path:
    """`package:relative/path` inside an installed package, else a file path (relative to `relative_to`)."""
    package, sep, inner = resource.partition(":")
    if sep and package.isidentifier():
        found = importlib.util.find_spec(package)
        if found is None or not found.submodule_search_locations:
            raise FileNotFoundError(f"robot model {resource!r}: package {package!r} is not installed")
        return Path(next(iter(found.submodule_search_locations))) / inner
    path = Path(resource)
    return path if path.is_absolute() else relative_to / path
