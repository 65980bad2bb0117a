"""A robot spec loaded into its simulator: MJCF into MuJoCo, URDF into PyBullet.

A scene sets joint positions by the model's own joint names, reports the simulator's own frame positions
(MuJoCo `data.xpos` / `site_xpos`, PyBullet `getLinkState` link frames) and renders the spec's gallery view with
the matching `Camera`, and the mask of the robot's pixels in it (the simulator's segmentation). A xacro model is
compiled for PyBullet, which reads URDF only. The gallery, chain-check and the tests that hold forward kinematics
and projection against the simulators use it; the environments (vkt_envs) build their own, richer scenes.
"""

from __future__ import annotations

import tempfile
from pathlib import Path
from typing import Protocol

import numpy as np

from vkt_chain.camera import Camera
from vkt_chain.robot import MJCF_SUFFIXES, RobotModel
from vkt_chain.spec import GalleryView, RobotSpec
from vkt_chain.urdf import PYBULLET_LINE, XACRO_SUFFIXES, standalone_urdf


class RobotScene(Protocol):
    robot: RobotModel
    simulator_frames: list[str]  # the robot's frames that the simulator itself tracks

    def set_joint_positions(self, q: np.ndarray) -> None: ...
    def frame_position(self, frame: str) -> np.ndarray: ...
    def render(self, view: GalleryView) -> tuple[np.ndarray, Camera]: ...
    def robot_mask(self, view: GalleryView) -> np.ndarray: ...
    def close(self) -> None: ...


def open_scene(spec: RobotSpec) -> RobotScene:
    if spec.model_path.suffix.lower() in MJCF_SUFFIXES:
        return MujocoScene(spec)
    return PybulletScene(spec)


def close_renderer(renderer) -> None:
    """`renderer.close()` (a `mujoco.Renderer`) in its own GL context. `Renderer.close` frees its GL objects in
    whichever context is current; with several renderers that may be another one's, whose framebuffer and textures
    it would then delete (that renderer's next image is black)."""
    context = getattr(renderer, "_gl_context", None)
    if context is not None:
        context.make_current()
    renderer.close()


class MujocoScene:
    def __init__(self, spec: RobotSpec):
        import mujoco

        self._mj = mujoco
        self.robot = spec.load_model()
        self.model = mujoco.MjModel.from_xml_path(str(spec.model_path))
        self.model.vis.quality.shadowsize = 0  # shadows off: software rendering is 10x faster
        self.data = mujoco.MjData(self.model)
        self._qpos = [int(self.model.joint(j).qposadr[0]) for j in self.robot.joint_names]
        self._renderers: dict[tuple[int, int], object] = {}

        def kind(frame: str):
            for obj in (mujoco.mjtObj.mjOBJ_BODY, mujoco.mjtObj.mjOBJ_SITE):
                if mujoco.mj_name2id(self.model, obj, frame) >= 0:
                    return obj
            return None

        self._kind = {f: kind(f) for f in self.robot.frame_names if f not in self.robot.extra_frames}
        self.simulator_frames = [f for f, k in self._kind.items() if k is not None and f != "world"]
        mujoco.mj_forward(self.model, self.data)

    def set_joint_positions(self, q: np.ndarray) -> None:
        self.data.qpos[self._qpos] = q
        self._mj.mj_forward(self.model, self.data)

    def frame_position(self, frame: str) -> np.ndarray:
        if self._kind.get(frame) == self._mj.mjtObj.mjOBJ_BODY:
            return self.data.body(frame).xpos.copy()
        if self._kind.get(frame) == self._mj.mjtObj.mjOBJ_SITE:
            return self.data.site(frame).xpos.copy()
        raise ValueError(f"MuJoCo scene of {self.robot.name!r} has no body or site {frame!r}")

    def render(self, view: GalleryView) -> tuple[np.ndarray, Camera]:
        camera = self._camera(view)
        renderer = self._renderer(view)
        renderer.update_scene(self.data, camera=view.camera)
        return renderer.render().copy(), camera

    def robot_mask(self, view: GalleryView) -> np.ndarray:
        """(H, W) bool: the pixels of the geoms of the robot's bodies."""
        self._camera(view)
        renderer = self._renderer(view)
        renderer.enable_segmentation_rendering()
        try:
            renderer.update_scene(self.data, camera=view.camera)
            segmentation = renderer.render()  # (H, W, 2): object id, object type; -1 where no object
        finally:
            renderer.disable_segmentation_rendering()
        bodies = [self.model.body(f).id for f, k in self._kind.items() if k == self._mj.mjtObj.mjOBJ_BODY]
        robot_geoms = np.flatnonzero(np.isin(self.model.geom_bodyid, bodies))
        is_geom = segmentation[..., 1] == self._mj.mjtObj.mjOBJ_GEOM
        return is_geom & np.isin(segmentation[..., 0], robot_geoms)

    def _camera(self, view: GalleryView) -> Camera:
        if view.camera is None:
            raise ValueError(f"robot {self.robot.name!r}: an MJCF gallery view needs a camera of the model")
        return Camera.from_mujoco(self.model, self.data, view.camera, view.width, view.height)

    def _renderer(self, view: GalleryView):
        size = (view.width, view.height)
        if size not in self._renderers:
            self._renderers[size] = self._mj.Renderer(self.model, view.height, view.width)
        return self._renderers[size]

    def close(self) -> None:
        """Frees every renderer's GL context, each in its own (a second close does nothing)."""
        for renderer in self._renderers.values():
            close_renderer(renderer)
        self._renderers.clear()

    def __del__(self) -> None:  # before the Renderers' own __del__, so that they too free in their own contexts
        # not contextlib.suppress: at interpreter shutdown this module's globals may be gone already, so may GL
        try:  # noqa: SIM105
            self.close()
        except Exception:
            pass


class PybulletScene:
    def __init__(self, spec: RobotSpec):
        import pybullet
        import pybullet_data

        self._pb = pybullet
        self.robot = spec.load_model()
        self.client = pybullet.connect(pybullet.DIRECT)
        pybullet.setAdditionalSearchPath(pybullet_data.getDataPath(), physicsClientId=self.client)
        pybullet.loadURDF("plane.urdf", physicsClientId=self.client)
        if spec.model_path.suffix.lower() in XACRO_SUFFIXES:  # PyBullet reads the compiled URDF, meshes absolute
            with tempfile.TemporaryDirectory(prefix="vkt-xacro-") as folder:
                compiled = Path(folder) / f"{spec.model_path.stem}.urdf"
                compiled.write_text(standalone_urdf(spec.model_path, spec.xacro_args))
                self.body = self._load(compiled, f"the URDF compiled from {spec.model_path}")
        else:
            self.body = self._load(spec.model_path, str(spec.model_path))
        self._joint_index, self._link_index = {}, {}
        for i in range(pybullet.getNumJoints(self.body, physicsClientId=self.client)):
            info = pybullet.getJointInfo(self.body, i, physicsClientId=self.client)
            self._joint_index[info[1].decode()] = i
            self._link_index[info[12].decode()] = i
        missing = [j for j in self.robot.joint_names if j not in self._joint_index]
        if missing:
            raise ValueError(f"PyBullet loaded {spec.model_path} without joints {missing}")
        self.simulator_frames = [f for f in self.robot.frame_names if f in self._link_index]

    def _load(self, urdf: Path, what: str) -> int:
        try:
            return self._pb.loadURDF(str(urdf), useFixedBase=True, physicsClientId=self.client)
        except self._pb.error as err:  # it says only "Cannot load URDF file."; its reasons went to stderr
            self.close()
            longest = max(map(len, urdf.read_text().splitlines()), default=0)
            why = (
                f"a line of {longest} characters, longer than the {PYBULLET_LINE} it reads at once (break the "
                "file into lines)"
                if longest > PYBULLET_LINE
                else "its b3Error lines above say why"
            )
            raise ValueError(f"PyBullet cannot load {what}: {why}") from err

    def set_joint_positions(self, q: np.ndarray) -> None:
        for name, value in zip(self.robot.joint_names, q, strict=True):
            self._pb.resetJointState(self.body, self._joint_index[name], float(value), physicsClientId=self.client)

    def frame_position(self, frame: str) -> np.ndarray:
        if frame not in self._link_index:
            raise ValueError(f"PyBullet scene of {self.robot.name!r} has no link {frame!r}")
        state = self._pb.getLinkState(
            self.body, self._link_index[frame], computeForwardKinematics=True, physicsClientId=self.client
        )
        return np.asarray(state[4])  # the URDF link frame (state[0] is the centre of mass)

    def render(self, view: GalleryView) -> tuple[np.ndarray, Camera]:
        rgba, _, camera = self._camera_image(view)
        return np.asarray(rgba, dtype=np.uint8).reshape(view.height, view.width, 4)[..., :3].copy(), camera

    def robot_mask(self, view: GalleryView) -> np.ndarray:
        """(H, W) bool: the pixels of the robot's body (the segmentation mask holds each pixel's body id)."""
        _, segmentation, _ = self._camera_image(view)
        return np.asarray(segmentation).reshape(view.height, view.width) == self.body

    def _camera_image(self, view: GalleryView):
        pb = self._pb
        view_matrix = pb.computeViewMatrix(view.eye, view.target, view.up, physicsClientId=self.client)
        projection = pb.computeProjectionMatrixFOV(
            view.fovy, view.width / view.height, 0.01, 20.0, physicsClientId=self.client
        )
        _, _, rgba, _, segmentation = pb.getCameraImage(
            view.width,
            view.height,
            view_matrix,
            projection,
            renderer=pb.ER_TINY_RENDERER,
            physicsClientId=self.client,
        )
        camera = Camera.from_pybullet(view_matrix, projection, view.width, view.height, tiny_renderer=True)
        return rgba, segmentation, camera

    def close(self) -> None:
        if self._pb.isConnected(self.client):
            self._pb.disconnect(self.client)
