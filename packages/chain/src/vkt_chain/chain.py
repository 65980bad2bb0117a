"""The kinematic chain: the ordered links (frame -> frame edges) that are drawn into the image.

`derive_chain` follows the kinematic tree from the base to each tip (the end effector, each finger), so the
gripper becomes a fork whose opening is visible. `end_effector_chain` keeps only the gripper (the paper's
end-effector ablation). `KeypointChain` draws links between given 2D keypoints, for data without a robot model.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from itertools import pairwise

import torch

from vkt_chain.camera import Camera
from vkt_chain.point_set import PointSet, project_points, sample_along_links
from vkt_chain.robot import RobotModel

Edge = tuple[str, str]


@dataclass(frozen=True, eq=False)
class KinematicChain:
    """Edges between frames of `robot`; each edge is a straight link from the first frame to the second."""

    robot: RobotModel
    edges: tuple[Edge, ...]
    variant: str = "full"

    def __post_init__(self) -> None:
        if not self.edges:
            raise ValueError(f"robot {self.robot.name!r}: a chain needs at least one edge")
        for edge in self.edges:
            if len(edge) != 2:
                raise ValueError(f"robot {self.robot.name!r}: an edge is a pair of frames, got {edge!r}")
            for frame in edge:
                self.robot.parent(frame)  # raises, naming the frame, when it does not exist
        object.__setattr__(self, "edges", tuple((str(a), str(b)) for a, b in self.edges))

    @property
    def frames(self) -> tuple[str, ...]:
        """Every frame the chain touches, in order of first appearance."""
        return tuple(dict.fromkeys(f for edge in self.edges for f in edge))

    def links(self, q: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """Start and end points (..., E, 3) of every edge for joint positions q (..., J)."""
        frames = self.frames
        positions = self.robot.frame_positions(q, frames)  # (..., F, 3)
        index = {f: i for i, f in enumerate(frames)}
        start = torch.tensor([index[a] for a, _ in self.edges], device=positions.device)
        end = torch.tensor([index[b] for _, b in self.edges], device=positions.device)
        return positions[..., start, :], positions[..., end, :]

    def points_3d(
        self,
        q: torch.Tensor,
        n_points: int | None = 100,
        points_per_edge: int | None = None,
        check_limits: bool = True,
    ) -> torch.Tensor:
        """World points (..., N, 3) along the links: N spread uniformly by arc length (the paper's rule), or
        `points_per_edge` per edge whatever its length (the authors' release). A joint far outside its limits is
        warned about once a call (`RobotModel.warn_outside_limits`) unless `check_limits` is False."""
        if check_limits:
            self.robot.warn_outside_limits(torch.as_tensor(q))
        start, end = self.links(q)
        return sample_along_links(start, end, n_points=n_points, points_per_edge=points_per_edge)


def derive_chain(
    robot: RobotModel, tips: Sequence[str] | None = None, base: str | Sequence[str] | None = None
) -> KinematicChain:
    """The union of the tree paths from the base to each tip (default: every leaf). Several bases (one per
    arm of a multi-arm model) each start the paths of the tips below them."""
    bases = [base] if isinstance(base, str) else list(base or [robot.root])
    tips = list(tips) if tips else [leaf for b in bases for leaf in _leaves(robot, b)]
    edges: dict[Edge, None] = {}
    for tip in tips:
        path = robot.path(robot.root, tip)
        start = next((b for b in bases if b in path), None)
        if start is None:
            raise ValueError(f"robot {robot.name!r}: tip {tip!r} is not below any base of {bases}")
        path = path[path.index(start) :]
        edges.update(dict.fromkeys(pairwise(path)))
    if not edges:
        raise ValueError(f"robot {robot.name!r}: no edge between bases {bases} and tips {tips}")
    return KinematicChain(robot, tuple(edges), "full")


def end_effector_chain(robot: RobotModel, end_effectors: Sequence[str], tips: Sequence[str] = ()) -> KinematicChain:
    """The grippers alone (the paper's end-effector ablation): paths from each end effector to the tips below
    it, so the opening stays visible; an end effector with no tip below it is a single point."""
    edges: dict[Edge, None] = {}
    for end_effector in end_effectors:
        below = [t for t in tips if t != end_effector and end_effector in robot.path(robot.root, t)]
        if below:
            edges.update(dict.fromkeys(derive_chain(robot, below, base=end_effector).edges))
        else:
            edges[(end_effector, end_effector)] = None
    return KinematicChain(robot, tuple(edges), "end_effector")


def _leaves(robot: RobotModel, base: str) -> list[str]:
    leaves, stack = [], [base]
    while stack:
        frame = stack.pop()
        children = robot.children(frame)
        if not children and frame != base:
            leaves.append(frame)
        stack.extend(reversed(children))
    return leaves


@dataclass(frozen=True)
class KeypointChain:
    """Links between 2D keypoints (indices into a (..., K, 2) array), for keypoint-annotated data."""

    edges: tuple[tuple[int, int], ...]
    n_keypoints: int

    def __post_init__(self) -> None:
        if not self.edges:
            raise ValueError("a keypoint chain needs at least one edge")
        for a, b in self.edges:
            if not (0 <= a < self.n_keypoints and 0 <= b < self.n_keypoints):
                raise ValueError(f"keypoint edge ({a}, {b}) is out of range for {self.n_keypoints} keypoints")

    def render(
        self,
        keypoints: torch.Tensor,
        width: int,
        height: int,
        keypoint_visible: torch.Tensor | None = None,
        n_points: int | None = 100,
        points_per_edge: int | None = None,
    ) -> PointSet:
        """Points along the links between keypoints (..., K, 2) in pixels. Links touching an unannotated
        keypoint (`keypoint_visible` False) get no points; points outside the image are invisible."""
        if keypoints.shape[-2:] != (self.n_keypoints, 2):
            raise ValueError(f"keypoints must have shape (..., {self.n_keypoints}, 2), got {tuple(keypoints.shape)}")
        a = [i for i, _ in self.edges]
        b = [j for _, j in self.edges]
        edge_mask = None
        if keypoint_visible is not None:
            edge_mask = keypoint_visible[..., a] & keypoint_visible[..., b]  # (..., E)
        pixels = sample_along_links(
            keypoints[..., a, :], keypoints[..., b, :], n_points, points_per_edge, edge_mask=edge_mask
        )
        u, v = pixels.unbind(-1)
        visible = (u >= -0.5) & (u <= width - 0.5) & (v >= -0.5) & (v <= height - 0.5)
        if edge_mask is not None:
            k = pixels.shape[-2] // len(self.edges) if points_per_edge else None
            valid = edge_mask.repeat_interleave(k, dim=-1) if k else edge_mask.any(-1, keepdim=True)
            visible = visible & valid
        return PointSet(pixels, visible, width, height)


def render_chain(
    chain: KinematicChain,
    q: torch.Tensor,
    cameras: Camera | Sequence[Camera],
    n_points: int | None = 100,
    points_per_edge: int | None = None,
) -> PointSet:
    """The visual kinematic chain: points along the links for joint positions q (..., J), projected into one
    camera (..., N, 2) or several (..., C, N, 2), with visibility (behind the camera or outside the image)."""
    return project_points(chain.points_3d(q, n_points, points_per_edge), cameras)
