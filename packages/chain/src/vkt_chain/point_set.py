"""Point sets: points sampled along the chain's links, projected into each view, with a visibility mask.

The paper samples points uniformly along links. We sample along the 3D links and then project, so that
perspective does not bias the density (a link pointing at the camera still gets its share of points). The
authors' release instead puts a fixed count of points on every edge, whatever its length; both are offered.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import torch

from vkt_chain.camera import Camera


def sample_along_links(
    start: torch.Tensor,
    end: torch.Tensor,
    n_points: int | None = 100,
    points_per_edge: int | None = None,
    edge_mask: torch.Tensor | None = None,
) -> torch.Tensor:
    """Points (..., N, D) on the segments start -> end (..., E, D), deterministic and differentiable in them.

    `n_points`: N points at equal arc-length spacing over all links, both ends included. `points_per_edge`:
    that many points at equal spacing on each edge, N = E * points_per_edge. Exactly one must be given.
    `edge_mask` (..., E): edges left out (their length counts as zero, so uniform sampling skips them).
    """
    if start.shape != end.shape or start.ndim < 2:
        raise ValueError(f"link starts and ends must share a shape (..., E, D), got {start.shape}, {end.shape}")
    if (n_points is None) == (points_per_edge is None):
        raise ValueError("give exactly one of n_points (uniform by arc length) and points_per_edge")
    if points_per_edge is not None:
        if points_per_edge < 1:
            raise ValueError(f"points_per_edge must be at least 1, got {points_per_edge}")
        t = torch.linspace(0, 1, points_per_edge, dtype=start.dtype, device=start.device)
        if points_per_edge == 1:
            t = t.new_full((1,), 0.5)
        points = start.unsqueeze(-2) + t[:, None] * (end - start).unsqueeze(-2)  # (..., E, k, D)
        return points.flatten(-3, -2)
    if n_points < 1:
        raise ValueError(f"n_points must be at least 1, got {n_points}")
    direction = end - start
    length = direction.detach().norm(dim=-1)  # (..., E); where points go is not differentiated
    if edge_mask is not None:
        length = length * edge_mask.to(length.dtype)
    cumulative = length.cumsum(-1)  # (..., E)
    total = cumulative[..., -1:]
    s = torch.linspace(0, 1, n_points, dtype=start.dtype, device=start.device) * total  # (..., N)
    edge = torch.searchsorted(cumulative.contiguous(), s.contiguous()).clamp(max=length.shape[-1] - 1)
    before = (cumulative - length).gather(-1, edge)
    edge_length = length.gather(-1, edge)
    t = torch.where(edge_length > 0, (s - before) / edge_length.clamp_min(1e-12), torch.zeros_like(s))
    gather = edge.unsqueeze(-1).expand(*edge.shape, start.shape[-1])
    return start.gather(-2, gather) + t.clamp(0, 1).unsqueeze(-1) * direction.gather(-2, gather)


@dataclass(frozen=True)
class PointSet:
    """Pixels (..., N, 2) of one or several views of the same image size, and which of them are visible."""

    pixels: torch.Tensor
    visible: torch.Tensor  # (..., N) bool: in front of the camera and inside the image
    width: int
    height: int

    def normalised(self) -> torch.Tensor:
        """Coordinates in [-1, 1]: -1 and 1 are the outer edges of the image (grid_sample's align_corners=False)."""
        size = self.pixels.new_tensor([self.width, self.height])
        return (self.pixels + 0.5) * 2 / size - 1

    @classmethod
    def from_normalised(
        cls, coords: torch.Tensor, width: int, height: int, visible: torch.Tensor | None = None
    ) -> PointSet:
        size = coords.new_tensor([width, height])
        pixels = (coords + 1) * size / 2 - 0.5
        if visible is None:
            visible = ((coords >= -1) & (coords <= 1)).all(-1)
        return cls(pixels, visible, width, height)


def project_points(points: torch.Tensor, cameras: Camera | Sequence[Camera]) -> PointSet:
    """Project world points (..., N, 3) into one camera -> (..., N, 2), or into C cameras -> (..., C, N, 2)."""
    single = isinstance(cameras, Camera)
    cameras = [cameras] if single else list(cameras)
    if not cameras:
        raise ValueError("project_points needs at least one camera")
    sizes = {(c.width, c.height) for c in cameras}
    if len(sizes) > 1:
        raise ValueError(f"cameras rendered together must share an image size, got {sorted(sizes)}")
    projections = [c.project(points) for c in cameras]
    pixels = torch.stack([p.pixels for p in projections], dim=-3)  # (..., C, N, 2)
    visible = torch.stack([p.visible for p in projections], dim=-2)  # (..., C, N)
    if single:
        pixels, visible = pixels.squeeze(-3), visible.squeeze(-2)
    width, height = sizes.pop()
    return PointSet(pixels, visible, width, height)
