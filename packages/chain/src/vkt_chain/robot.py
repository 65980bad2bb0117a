"""Robot models from URDF, xacro or MJCF, and batched, differentiable forward kinematics in torch.

A robot is a tree of named frames (URDF links, MJCF bodies and sites) driven by named joints, plus optional
extra frames: points rigidly attached to a frame (a fingertip, a tool centre point) that the file does not name.
"""

from __future__ import annotations

import copy
import logging
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pytorch_kinematics as pk
import torch

from vkt_chain.mjcf import build_mjcf_kinematics
from vkt_chain.urdf import URDF_SUFFIXES, XACRO_SUFFIXES, build_urdf_kinematics
from vkt_core.names import did_you_mean

MJCF_SUFFIXES = (".xml", ".mjcf")
LIMIT_MARGIN = 0.1  # of a joint's range: positions beyond a limit by more are warned about (`warn_outside_limits`)
log = logging.getLogger(__name__)


@dataclass(frozen=True)
class ExtraFrame:
    """A point fixed in frame `parent`, at `offset` (metres, in the parent's axes)."""

    parent: str
    offset: tuple[float, float, float]


class RobotModel:
    """Named frames and joints of one robot (or of several arms in one file, such as ALOHA's)."""

    def __init__(
        self,
        name: str,
        kinematics: pk.Chain,
        extra_frames: Mapping[str, ExtraFrame] | None = None,
        source: str = "",
    ):
        self.name = name
        self.source = source
        self._kinematics = {(torch.float64, "cpu"): kinematics.to(dtype=torch.float64)}
        self.joint_names: tuple[str, ...] = tuple(kinematics.get_joint_parameter_names())
        self._parent: dict[str, str | None] = _parent_map(kinematics)
        self.extra_frames: dict[str, ExtraFrame] = dict(extra_frames or {})
        for frame, extra in self.extra_frames.items():
            if frame in self._parent:
                raise ValueError(f"robot {name!r}: extra frame {frame!r} already exists in {source}")
            self._check_frame(extra.parent, f"parent of extra frame {frame!r}")
            if len(extra.offset) != 3:
                raise ValueError(f"robot {name!r}: offset of extra frame {frame!r} must be 3 numbers")
            self._parent[frame] = extra.parent
        self.joint_limits, self.limited = _joint_limits(kinematics, len(self.joint_names))

    # --- loading ------------------------------------------------------------------------------------------
    @classmethod
    def from_file(
        cls,
        path: str | Path,
        name: str | None = None,
        extra_frames: Mapping[str, ExtraFrame] | None = None,
        root_bodies: list[str] | None = None,
        xacro_args: Mapping[str, str] | None = None,
    ) -> RobotModel:
        """Load a URDF (`.urdf`), a xacro (`.xacro`, compiled with `xacro_args`) or an MJCF (`.xml`, `.mjcf`);
        `root_bodies` picks the robot in an MJCF scene. What a URDF holds beyond its kinematics is left out,
        and logged in one warning when it was not well-formed standard URDF (see vkt_chain.urdf)."""
        path = Path(path)
        if not path.is_file():
            raise FileNotFoundError(f"robot model file not found: {path}")
        suffix = path.suffix.lower()
        if suffix in URDF_SUFFIXES + XACRO_SUFFIXES:
            kinematics = build_urdf_kinematics(path, xacro_args)
        elif suffix in MJCF_SUFFIXES:
            kinematics = build_mjcf_kinematics(path, root_bodies)
        else:
            raise ValueError(
                f"robot model {path}: expected a URDF ({', '.join(URDF_SUFFIXES)}) or an MJCF "
                f"({', '.join(MJCF_SUFFIXES)}) file, or a xacro ({', '.join(XACRO_SUFFIXES)}), got {suffix!r}"
            )
        return cls(name or path.stem, kinematics, extra_frames, source=str(path))

    # --- structure ----------------------------------------------------------------------------------------
    @property
    def frame_names(self) -> tuple[str, ...]:
        return tuple(self._parent)

    @property
    def root(self) -> str:
        return next(f for f, p in self._parent.items() if p is None)

    def parent(self, frame: str) -> str | None:
        self._check_frame(frame)
        return self._parent[frame]

    def children(self, frame: str) -> list[str]:
        self._check_frame(frame)
        return [f for f, p in self._parent.items() if p == frame]

    def path(self, start: str, end: str) -> list[str]:
        """Frames from `start` down to `end` (both included); `start` must be an ancestor of `end`."""
        self._check_frame(start)
        frames = [end]
        while frames[-1] != start:
            parent = self.parent(frames[-1])
            if parent is None:
                raise ValueError(f"robot {self.name!r}: frame {start!r} is not an ancestor of {end!r}")
            frames.append(parent)
        return frames[::-1]

    def _check_frame(self, frame: str, what: str = "frame") -> None:
        if frame not in self._parent:
            hint = did_you_mean(frame, self._parent, n=3)
            raise ValueError(f"robot {self.name!r}: unknown {what} {frame!r}{hint}")

    # --- joints -------------------------------------------------------------------------------------------
    def joint_vector(self, positions: Mapping[str, float], default: float | None = None) -> np.ndarray:
        """Joint positions in `joint_names` order from a name -> value mapping."""
        unknown = sorted(set(positions) - set(self.joint_names))
        if unknown:
            raise ValueError(f"robot {self.name!r}: unknown joints {unknown}; it has {list(self.joint_names)}")
        missing = [j for j in self.joint_names if j not in positions]
        if missing and default is None:
            raise ValueError(f"robot {self.name!r}: no position given for joints {missing}")
        return np.array([positions.get(j, default) for j in self.joint_names], dtype=np.float64)

    def _check_joints(self, q: torch.Tensor) -> None:
        if q.ndim == 0 or q.shape[-1] != len(self.joint_names):
            raise ValueError(
                f"robot {self.name!r}: joint positions must have shape (..., {len(self.joint_names)}) "
                f"for joints {list(self.joint_names)}, got {tuple(q.shape)}"
            )
        if not q.is_floating_point():
            raise ValueError(f"robot {self.name!r}: joint positions must be float32 or float64, got {q.dtype}")
        if not torch.isfinite(q).all():
            raise ValueError(f"robot {self.name!r}: joint positions contain NaN or infinity")

    def warn_outside_limits(self, q: torch.Tensor) -> None:
        """One warning for each limited joint whose positions in q (..., J) lie far outside its limits (beyond
        them by more than LIMIT_MARGIN of its range: more than a simulator's soft limits give, as wrong units or
        a wrong joint order make), with how many of the positions do and the farthest."""
        values = q.detach().reshape(-1, q.shape[-1]).double().cpu().numpy()
        lower, upper = self.joint_limits.T
        margin = LIMIT_MARGIN * (upper - lower)
        outside = ((values < lower - margin) | (values > upper + margin)) & self.limited  # (B, J)
        for j in np.flatnonzero(outside.any(0)):
            far = values[outside[:, j], j]
            log.warning(
                "robot %r: joint %r at %.6g lies far outside its limits [%.6g, %.6g] (%d of %d positions); are the "
                "joint positions in the robot's order and units (radians, metres)?", self.name, self.joint_names[j],
                far[np.argmax(np.abs(far))], lower[j], upper[j], len(far), len(values),
            )  # fmt: skip

    # --- forward kinematics -------------------------------------------------------------------------------
    def frame_positions(self, q: torch.Tensor | np.ndarray, frames: Sequence[str]) -> torch.Tensor:
        """World positions (..., F, 3) of `frames` for joint positions q (..., J); dtype and device follow q."""
        q = torch.as_tensor(q)
        self._check_joints(q)
        for frame in frames:
            self._check_frame(frame)
        batch = q.shape[:-1]
        kinematics = self._kinematics_for(q.dtype, q.device)
        # Extra frames are points in their (real) parent frame; real frames are the origin of their own.
        anchors = [self.extra_frames[f].parent if f in self.extra_frames else f for f in frames]
        offsets = torch.tensor(
            [self.extra_frames[f].offset if f in self.extra_frames else (0.0, 0.0, 0.0) for f in frames],
            dtype=q.dtype,
            device=q.device,
        )  # (F, 3)
        index = torch.as_tensor(kinematics.get_frame_indices(*anchors), device=q.device)
        transforms = kinematics.forward_kinematics_tensor(q.reshape(-1, q.shape[-1]))  # (all frames, B, 4, 4)
        T = transforms[index].transpose(0, 1)  # (B, F, 4, 4)
        points = torch.einsum("bfij,fj->bfi", T[..., :3, :3], offsets) + T[..., :3, 3]
        return points.reshape(*batch, len(frames), 3)

    def _kinematics_for(self, dtype: torch.dtype, device: torch.device) -> pk.Chain:
        key = (dtype, str(device))
        if key not in self._kinematics:
            reference = self._kinematics[(torch.float64, "cpu")]
            self._kinematics[key] = copy.deepcopy(reference).to(dtype=dtype, device=device)
        return self._kinematics[key]

    def __repr__(self) -> str:
        return f"RobotModel({self.name!r}, {len(self.joint_names)} joints, {len(self._parent)} frames)"


def _parent_map(kinematics: pk.Chain) -> dict[str, str | None]:
    names = kinematics.get_frame_names(exclude_fixed=False)
    parent: dict[str, str | None] = {}
    children: dict[str, Iterable[str]] = {n: [c.name for c in kinematics.find_frame(n).children] for n in names}
    roots = set(names) - {c for cs in children.values() for c in cs}
    stack = [(r, None) for r in sorted(roots)]
    while stack:  # depth-first, children in file order
        frame, up = stack.pop()
        parent[frame] = up
        stack.extend((c, frame) for c in reversed(list(children[frame])))
    return parent


def _joint_limits(kinematics: pk.Chain, n_joints: int) -> tuple[np.ndarray, np.ndarray]:
    """(J, 2) lower and upper limits, and (J,) whether the model gives them: a joint without gets (-pi, pi)."""
    limits, limited = np.tile([-np.pi, np.pi], (n_joints, 1)), np.zeros(n_joints, dtype=bool)
    try:
        lower, upper = kinematics.get_joint_limits()
    except (TypeError, ValueError):
        return limits, limited
    for j, (lo, hi) in enumerate(zip(lower, upper, strict=True)):
        if np.isfinite(lo) and np.isfinite(hi) and hi > lo:
            limits[j], limited[j] = (lo, hi), True
    return limits, limited
