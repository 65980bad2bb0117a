"""Does a chain lie on the robot? Its points in one camera held against a simulator's mask of the robot's pixels.

The one count behind `vkt chain-check` and the environments' checks of their recorded chain labels: a simulator
supplies its mask of the robot's own pixels (MuJoCo's segmentation render, PyBullet's body-id mask) and, where it
has one, its depth render; `chain_agreement` says how many of the chain's points land on the robot, how many land
elsewhere, how many are hidden behind another object and how many are outside the image.

A point is on the robot when a robot pixel lies within `tolerance_px` pixels of it in x and y (a square window:
the chain runs along link axes, and fingers or links seen edge-on are a pixel or two wide, so the rasteriser's
rounding can miss them by one). A point that is not on the robot is occluded when the depth render shows a surface
nearer than the point, by more than `depth_margin`, at the point's pixel: the robot cannot be seen there.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class ChainAgreement:
    """How a camera's chain points fall on a render: on robot pixels, elsewhere, hidden behind another object, or
    outside the image (or behind the camera). The four add up to the chain's points; agreements add up too, so
    several frames or cameras pool into one."""

    on_robot: int
    off_robot: int
    occluded: int  # a non-robot surface in front of the point: the robot cannot be seen there
    outside: int  # not in the image: outside it or behind the camera

    @property
    def seen(self) -> int:
        """The points in the image and not occluded: those that can show whether the chain lies on the robot."""
        return self.on_robot + self.off_robot

    @property
    def fraction(self) -> float:
        """Of the points seen, the share that falls on robot pixels (1.0 when none is seen)."""
        return self.on_robot / self.seen if self.seen else 1.0

    @property
    def of_all(self) -> float:
        """Of all the chain's points, the share that falls on robot pixels: points outside the image or occluded
        count as misses (chain-check's figure, where the camera should see the whole robot)."""
        total = self.seen + self.occluded + self.outside
        return self.on_robot / total if total else 1.0

    def __add__(self, other: ChainAgreement) -> ChainAgreement:
        return ChainAgreement(
            self.on_robot + other.on_robot,
            self.off_robot + other.off_robot,
            self.occluded + other.occluded,
            self.outside + other.outside,
        )


def points_on_robot(
    pixels: np.ndarray, robot_mask: np.ndarray, tolerance_px: int = 1, visible: np.ndarray | None = None
) -> np.ndarray:
    """(N,) bool: the point (u, v) of `pixels` (N, 2) is in the image (`visible` (N,), default: all of them) and a
    pixel of `robot_mask` (H, W) bool within `tolerance_px` of it is set. Points are rounded to the nearest pixel,
    clamped into the image."""
    if tolerance_px < 0:
        raise ValueError(f"tolerance_px must be a number of pixels >= 0, got {tolerance_px}")
    height, width = robot_mask.shape
    u, v = _pixel_indices(pixels, width, height)
    on = np.zeros(len(u), dtype=bool)
    for du in range(-tolerance_px, tolerance_px + 1):
        for dv in range(-tolerance_px, tolerance_px + 1):
            on |= robot_mask[(v + dv).clip(0, height - 1), (u + du).clip(0, width - 1)]
    return on if visible is None else on & np.asarray(visible, dtype=bool)


def chain_agreement(
    pixels: np.ndarray,
    robot_mask: np.ndarray,
    *,
    visible: np.ndarray | None = None,
    depth: np.ndarray | None = None,
    depth_render: np.ndarray | None = None,
    tolerance_px: int = 1,
    depth_margin: float = 0.0,
) -> ChainAgreement:
    """How the chain points `pixels` (N, 2) of one camera fall on `robot_mask` (H, W) bool, the robot's pixels in
    that camera's render. `visible` (N,) marks the points in the image (default: all). With `depth` (N,), the
    points' distances along the optical axis, and `depth_render` (H, W), the render's, in the same unit, a point off
    the robot whose pixel shows a surface nearer than `depth - depth_margin` is occluded; without them none is."""
    pixels = np.asarray(pixels, dtype=np.float64).reshape(-1, 2)
    visible = np.ones(len(pixels), dtype=bool) if visible is None else np.asarray(visible, dtype=bool)
    on = points_on_robot(pixels, robot_mask, tolerance_px, visible)
    occluded = np.zeros(len(pixels), dtype=bool)
    if (depth is None) != (depth_render is None):
        raise ValueError("chain_agreement needs both the points' depth and the depth render, or neither")
    if depth is not None:
        u, v = _pixel_indices(pixels, robot_mask.shape[1], robot_mask.shape[0])
        occluded = visible & ~on & (np.asarray(depth_render)[v, u] < np.asarray(depth, dtype=np.float64) - depth_margin)
    off = visible & ~on & ~occluded
    return ChainAgreement(int(on.sum()), int(off.sum()), int(occluded.sum()), int((~visible).sum()))


def _pixel_indices(pixels: np.ndarray, width: int, height: int) -> tuple[np.ndarray, np.ndarray]:
    """Column and row of each point's nearest pixel, clamped into the image."""
    uv = np.round(np.asarray(pixels, dtype=np.float64)).astype(int).reshape(-1, 2)
    return uv[:, 0].clip(0, width - 1), uv[:, 1].clip(0, height - 1)
