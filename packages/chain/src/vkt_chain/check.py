"""Does the chain sit on the robot? The spec's chain drawn over the simulator's own render of the robot, and the
fraction of its points that land on the robot's pixels (the simulator's segmentation mask).

    vkt chain-check panda                                   # a shipped robot, its spec's gallery view
    vkt chain-check my_robot.yaml --camera top wrist        # named cameras of an MJCF scene
    vkt chain-check my_robot.yaml --out chain-check.png

One `camera: fraction; frames on the robot K/F` line per camera. The picture shows the points on the robot in
red and the others in yellow. The robot stands in its spec's home posture; a point within `--tolerance` pixels
(default 1, for the rasteriser's rounding at thin links) of a robot pixel is on the robot. The fraction counts all
N points of the chain, so points outside the image count as misses: a camera that sees the whole robot, with the
model, the spec's extra frames and the camera conventions right, gives 0.9 or more for an arm whose links run
between its joint frames (docs/your-robot.md has measured numbers); a wrong extra frame, a frame tree that is not
the simulator's or a camera that looks elsewhere gives less, and the yellow points show where.

An arm whose links are offset from the line between its joint frames (UR-type: the upper arm runs beside the line
from shoulder to elbow) scores well below 0.9 however right its spec. Its frames, on the joint axes inside the
joints' housings, are on the robot all the same, so the line also counts the chain's frames on the robot's pixels
and names (three at most) those that are not: a wrong extra frame shows by its name. A right spec's frames are all
on the robot but for the tips of thin fingers and the odd link frame outside its link (docs/your-robot.md).

A URDF scene (PyBullet) has one camera, the spec's gallery view, named `gallery`; an MJCF scene has the
model's cameras, and `gallery` for the one its spec's gallery view names.
"""

from __future__ import annotations

import dataclasses
import logging
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import torch

from vkt_chain.agreement import chain_agreement, points_on_robot
from vkt_chain.chain import render_chain
from vkt_chain.draw import CURRENT, OFF_ROBOT, draw_point_sets, png_path, save_png, side_by_side
from vkt_chain.point_set import PointSet, project_points
from vkt_chain.robot import MJCF_SUFFIXES
from vkt_chain.scenes import open_scene
from vkt_chain.spec import GalleryView, RobotSpec, load_robot_spec

log = logging.getLogger(__name__)

GALLERY = "gallery"  # the spec's own gallery view


@dataclass(frozen=True)
class CameraCheck:
    camera: str
    on_robot: float  # fraction of the chain's points that land on robot pixels
    frames: int  # how many frames the chain has
    frames_off: tuple[str, ...]  # those that do not land on robot pixels
    overlay: np.ndarray  # (H, W, 3) the render with the chain drawn over it

    @property
    def line(self) -> str:
        off = f" (off: {', '.join(self.frames_off[:3])}{', ...' if len(self.frames_off) > 3 else ''})"
        on = f"frames on the robot {self.frames - len(self.frames_off)}/{self.frames}"
        return f"{self.camera}: {self.on_robot:.3f}; {on}{off if self.frames_off else ''}"


def check_chain(
    spec: RobotSpec, cameras: Sequence[str] = (), n_points: int = 100, tolerance: int = 1
) -> list[CameraCheck]:
    """Render the robot in its home posture through each camera (default: the spec's gallery view) and hold the
    chain's points against the simulator's mask of the robot's pixels, grown by `tolerance` pixels."""
    if tolerance < 0:
        raise ValueError(f"tolerance must be a number of pixels >= 0, got {tolerance}")
    views = [(name, _view(spec, name)) for name in cameras or [GALLERY]]
    q = spec.home_posture()
    scene = open_scene(spec)
    try:
        scene.set_joint_positions(q)
        renders = [(name, *scene.render(view), scene.robot_mask(view)) for name, view in views]
    finally:
        scene.close()
    frames = spec.chain().frames
    at_frames = spec.load_model().frame_positions(torch.from_numpy(q), list(frames))
    checks = []
    for (name, view), (_, image, camera, mask) in zip(views, renders, strict=True):
        points = render_chain(spec.chain(), torch.from_numpy(q), camera, n_points=n_points)
        pixels, visible = points.pixels.detach().numpy(), points.visible.numpy()
        agreement = chain_agreement(pixels, mask, visible=visible, tolerance_px=tolerance)
        on = torch.from_numpy(points_on_robot(pixels, mask, tolerance, visible))
        at = project_points(at_frames, camera)
        frames_on = points_on_robot(at.pixels.detach().numpy(), mask, tolerance, at.visible.numpy()).tolist()
        hits = PointSet(points.pixels, on, points.width, points.height)
        misses = PointSet(points.pixels, points.visible & ~on, points.width, points.height)
        overlay = draw_point_sets(image, [hits, misses], colours=[CURRENT, OFF_ROBOT])
        label = view.camera if name == GALLERY and view.camera else name
        off = tuple(f for f, hit in zip(frames, frames_on, strict=True) if not hit)
        checks.append(CameraCheck(label, agreement.of_all, len(frames), off, overlay))
    return checks


def _view(spec: RobotSpec, name: str) -> GalleryView:
    if name == GALLERY:
        return spec.gallery
    if spec.model_path.suffix.lower() not in MJCF_SUFFIXES:
        raise ValueError(
            f"robot {spec.name!r}: a URDF scene has one camera, the spec's gallery view {GALLERY!r}; got {name!r}"
        )
    return dataclasses.replace(spec.gallery, camera=name)


def run_check(
    spec: str | Path, cameras: Sequence[str] = (), out: Path | None = None, n_points: int = 100, tolerance: int = 1
) -> list[str]:
    """`check_chain` for a shipped robot's name or a spec file: writes the picture (default
    chain-check-ROBOT.png) and returns one `camera: fraction; frames on the robot K/F` line per camera."""
    robot = load_robot_spec(spec)
    out = png_path(out or Path(f"chain-check-{robot.name}.png"))  # before the renders
    checks = check_chain(robot, cameras, n_points, tolerance)
    written = save_png(side_by_side([c.overlay for c in checks]), out)
    log.info("wrote %s", written)
    return [c.line for c in checks]
