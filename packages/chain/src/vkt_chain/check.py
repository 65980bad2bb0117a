"""Does the chain sit on the robot? The spec's chain drawn over the simulator's own render of the robot, and the
fraction of its points that land on the robot's pixels (the simulator's segmentation mask).

    vkt chain-check panda                                   # a shipped robot, its spec's gallery view
    vkt chain-check my_robot.yaml --camera top wrist        # named cameras of an MJCF scene
    vkt chain-check my_robot.yaml --out chain-check.png

One `camera: fraction; frames on the robot K/F (off: ...; outside the image: ...)` line per camera. The picture
shows the points on the robot in red and the others in yellow. The robot stands in its spec's home posture; a point
within `--tolerance` pixels (default 1, for the rasteriser's rounding at thin links) of a robot pixel is on the
robot. The fraction counts all N points of the chain, so points outside the image count as misses: a camera that
sees the whole robot, with the model, the spec's extra frames and the camera conventions right, gives 0.9 or more
for an arm whose links run between its joint frames (docs/your-robot.md has measured numbers); a wrong extra frame,
a frame tree that is not the simulator's or a camera that looks elsewhere gives less, and the yellow points show
where. A camera that sees part of the robot only (a benchmark's camera looking at the table) cannot reach 0.9 of
all points, so where some fall outside the image the line also gives the fraction of those in it, and how many they
are: `static: 0.300, 1.000 of the 30 points in the image; frames on the robot 9/14 (outside the image: panda_link0,
panda_link1, panda_link2, ...)`.

An arm whose links are offset from the line between its joint frames (UR-type: the upper arm runs beside the line
from shoulder to elbow) scores well below 0.9 however right its spec. Its frames, on the joint axes inside the
joints' housings, are on the robot all the same, so the line also counts the chain's frames on the robot's pixels
and names (three at most) those that are not: a wrong extra frame shows by its name. A right spec's frames are all
on the robot but for the tips of thin fingers and the odd link frame outside its link (docs/your-robot.md).

A camera is `gallery`, the spec's gallery view, one of the spec's own `cameras` (look-at views, URDF scenes) or, in
an MJCF scene, one of the model's cameras.
"""

from __future__ import annotations

import dataclasses
import logging
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import torch

from vkt_chain.agreement import ChainAgreement, chain_agreement, points_on_robot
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
    agreement: ChainAgreement  # how the chain's points fall on the robot's pixels
    frames: int  # how many frames the chain has
    frames_off: tuple[str, ...]  # those in the image that do not land on robot pixels
    frames_outside: tuple[str, ...]  # those outside the image
    overlay: np.ndarray  # (H, W, 3) the render with the chain drawn over it

    @property
    def on_robot(self) -> float:
        """The fraction of all the chain's points that land on robot pixels."""
        return self.agreement.of_all

    @property
    def line(self) -> str:
        counts = self.agreement
        figure = f"{self.on_robot:.3f}"
        if counts.outside:
            figure += f", {counts.fraction:.3f} of the {counts.seen} points in the image"
        on = self.frames - len(self.frames_off) - len(self.frames_outside)
        named = [f"{what}: {_names(frames)}" for what, frames in
                 (("off", self.frames_off), ("outside the image", self.frames_outside)) if frames]  # fmt: skip
        return f"{self.camera}: {figure}; frames on the robot {on}/{self.frames}" + (
            f" ({'; '.join(named)})" if named else ""
        )


def _names(frames: tuple[str, ...]) -> str:
    return ", ".join(frames[:3]) + (", ..." if len(frames) > 3 else "")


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
        frames_in = at.visible.tolist()
        hits = PointSet(points.pixels, on, points.width, points.height)
        misses = PointSet(points.pixels, points.visible & ~on, points.width, points.height)
        overlay = draw_point_sets(image, [hits, misses], colours=[CURRENT, OFF_ROBOT])
        label = view.camera if name == GALLERY and view.camera else name
        off = tuple(f for f, hit, seen in zip(frames, frames_on, frames_in, strict=True) if seen and not hit)
        outside = tuple(f for f, seen in zip(frames, frames_in, strict=True) if not seen)
        checks.append(CameraCheck(label, agreement, len(frames), off, outside, overlay))
    return checks


def _view(spec: RobotSpec, name: str) -> GalleryView:
    if name == GALLERY:
        return spec.gallery
    if name in spec.cameras:
        return spec.cameras[name]
    if spec.model_path.suffix.lower() not in MJCF_SUFFIXES:
        known = ", ".join([GALLERY, *spec.cameras])
        raise ValueError(
            f"robot {spec.name!r}: a URDF scene has the spec's gallery view and its own cameras ({known}); got {name!r}"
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
