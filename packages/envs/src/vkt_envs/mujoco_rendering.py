"""Rendering the named cameras of a MuJoCo model for the MuJoCo environments (ALOHA, Meta-World).

Only the cameras an environment was asked for are rendered, at one resolution, with shadows, reflections and
multisampling off by default: in software rendering (OSMesa) shadows cost about 10x, 4x multisampling about 5x and
Meta-World's reflective floor and table about 1.5x (18.8 against 12.0 ms a 64 x 64 frame here). Each image comes
with the vkt_chain `Camera` that projects onto it (`Camera.from_mujoco`, so the chain of a robot whose model root is
MuJoCo's world frame lands on the robot's pixels). Segmentation and depth renders check exactly that:
`chain_on_robot` counts the chain points that fall on the robot's own pixels.
"""

from __future__ import annotations

import dataclasses
import os
import weakref
from collections.abc import Iterable, Mapping

# MUJOCO_GL as vkt_chain sets it (osmesa unless the user chose another, such as egl): MuJoCo (and dm_control) read
# these when first imported, so this module is imported before either in the environment packages.
os.environ.setdefault("MUJOCO_GL", "osmesa")
os.environ.setdefault("PYOPENGL_PLATFORM", os.environ["MUJOCO_GL"])

import mujoco
import numpy as np

from vkt_chain import Camera, ChainAgreement, chain_agreement
from vkt_chain.scenes import close_renderer


class CameraRenderer:
    """Renders `cameras` (public name -> the model's camera name) of `model` at `width` x `height`."""

    def __init__(
        self, model: mujoco.MjModel, cameras: Mapping[str, str], width: int, height: int, antialias: bool = False
    ):
        self.model = model
        self.cameras = dict(cameras)
        self.width, self.height = int(width), int(height)
        missing = [c for c in self.cameras.values() if mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_CAMERA, c) < 0]
        if missing:
            known = [model.camera(i).name for i in range(model.ncam)]
            raise ValueError(f"the MuJoCo model has no cameras {missing}; it has {known}")
        model.vis.quality.shadowsize = 0  # read when the rendering context is made, so before the Renderer
        if not antialias:
            model.vis.quality.offsamples = 0
        model.vis.global_.offwidth = max(model.vis.global_.offwidth, self.width)
        model.vis.global_.offheight = max(model.vis.global_.offheight, self.height)
        self._renderer: mujoco.Renderer | None = None

    @property
    def renderer(self) -> mujoco.Renderer:
        if self._renderer is None:  # the GL context is made on first use, in the process that renders
            self._renderer = mujoco.Renderer(self.model, self.height, self.width)
            self._renderer.scene.flags[mujoco.mjtRndFlag.mjRND_REFLECTION] = False  # kept by every update_scene
            # freed in its own context when this is closed, collected, or at the latest at interpreter exit,
            # while the modules it needs are still there (a __del__ would run after they are torn down)
            self._free = weakref.finalize(self, close_renderer, self._renderer)
        return self._renderer

    def images(self, data: mujoco.MjData, names: Iterable[str] | None = None) -> dict[str, np.ndarray]:
        """(H, W, 3) uint8 per camera, for the current state of `data` (after mj_forward or mj_step)."""
        out = {}
        for name in names or self.cameras:
            self.renderer.update_scene(data, camera=self.cameras[name])
            out[name] = self.renderer.render().copy()
        return out

    def placed_cameras(self, data: mujoco.MjData, names: Iterable[str] | None = None) -> dict[str, Camera]:
        out = {}
        for name in names or self.cameras:
            camera = Camera.from_mujoco(self.model, data, self.cameras[name], self.width, self.height)
            out[name] = dataclasses.replace(camera, name=name) if camera.name != name else camera
        return out

    def segmentation(self, data: mujoco.MjData, name: str) -> np.ndarray:
        """(H, W, 2) int: per pixel the id and the `mjtObj` type of the object seen (-1, -1: nothing)."""
        renderer = self.renderer
        renderer.enable_segmentation_rendering()
        try:
            renderer.update_scene(data, camera=self.cameras[name])
            return renderer.render().copy()
        finally:
            renderer.disable_segmentation_rendering()

    def depth(self, data: mujoco.MjData, name: str) -> np.ndarray:
        """(H, W) float: distance along the optical axis to the surface seen at each pixel, metres."""
        renderer = self.renderer
        renderer.enable_depth_rendering()
        try:
            renderer.update_scene(data, camera=self.cameras[name])
            return renderer.render().copy()
        finally:
            renderer.disable_depth_rendering()

    def close(self) -> None:
        if self._renderer is not None:  # in its own GL context: there is one renderer per Meta-World task
            self._free()
            self._renderer = None


@dataclasses.dataclass(frozen=True, eq=False)
class RobotParts:
    """Which of a model's rendered objects belong to the robot: its geoms, and the sites (markers) on its bodies."""

    geoms: np.ndarray  # (ngeom,) bool
    sites: np.ndarray  # (nsite,) bool

    @classmethod
    def below(cls, model: mujoco.MjModel, root_bodies: Iterable[str]) -> RobotParts:
        """The objects of `root_bodies` and of every body below them."""
        roots = set()
        for name in root_bodies:
            body = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, name)
            if body < 0:
                raise ValueError(f"the MuJoCo model has no body {name!r}")
            roots.add(body)
        inside = np.zeros(model.nbody, dtype=bool)
        for body in range(model.nbody):  # parents come before their children in MuJoCo's body order
            inside[body] = body in roots or (body > 0 and inside[model.body_parentid[body]])
        return cls(inside[model.geom_bodyid], inside[model.site_bodyid])

    def mask(self, segmentation: np.ndarray) -> np.ndarray:
        """(...) bool: where a segmentation render (..., 2) shows the robot."""
        ids, types = segmentation[..., 0], segmentation[..., 1]
        geom = (types == int(mujoco.mjtObj.mjOBJ_GEOM)) & self.geoms[
            np.where(types == int(mujoco.mjtObj.mjOBJ_GEOM), ids, 0)
        ]
        site = (types == int(mujoco.mjtObj.mjOBJ_SITE)) & self.sites[
            np.where(types == int(mujoco.mjtObj.mjOBJ_SITE), ids, 0)
        ]
        return geom | site


def chain_on_robot(
    renderer: CameraRenderer,
    data: mujoco.MjData,
    name: str,
    pixels: np.ndarray,
    depth: np.ndarray,
    robot: RobotParts,
    tolerance_px: int = 1,
) -> ChainAgreement:
    """Checks chain points of camera `name` against its segmentation and depth renders of the state in `data`:
    `pixels` (N, 2) are the points inside the image (u, v), `depth` (N,) their distance along the optical axis
    (`vkt_chain.chain_agreement` counts them: on the robot within `tolerance_px`, occluded, or off it)."""
    robot_mask = robot.mask(renderer.segmentation(data, name))
    depth_render = renderer.depth(data, name)
    return chain_agreement(pixels, robot_mask, depth=depth, depth_render=depth_render, tolerance_px=tolerance_px)


def recorded_chain_agreement(env, observation, n_points: int = 100, tolerance_px: int = 1) -> dict[str, ChainAgreement]:
    """Per camera, how the chain labels that `vkt_envs.recording` stores for `observation` fall on the robot.

    `env` is a MuJoCo environment of this package (it exposes `renderer`, `data` and `robot_parts`) whose current
    state is the one `observation` was made in (its last reset or step)."""
    import torch

    from vkt_chain import load_robot_spec
    from vkt_envs.recording import to_episode

    chain = load_robot_spec(env.robot).chain()
    actions = np.zeros((1, env.action_space.size), dtype=np.float32)
    episode = to_episode(env, None, [observation], actions, chain, n_points, {})
    points = chain.points_3d(torch.from_numpy(observation.joint_positions[None]), n_points=n_points)[0]
    out = {}
    for c, name in enumerate(env.camera_names):
        visible = episode.chain_visible[0, c]
        depth = observation.cameras[name].project(points).depth.numpy()[visible]
        pixels = episode.chains[0, c][visible]
        out[name] = chain_on_robot(env.renderer, env.data, name, pixels, depth, env.robot_parts, tolerance_px)
    return out
