"""What the PyBullet scenes share (Calvin's Panda tabletop, the Kuka pick-and-place): one fixed-base arm with two
fingers in a DIRECT-mode world, driven to end-effector poses by inverse kinematics, seen by one static camera
through PyBullet's tiny renderer.

A scene subclasses `PybulletScene`: its `__init__` calls `super().__init__` (the world: physics settings and the
floor), loads its bodies and sets the arm's attributes, then calls `_finish` (the home posture, the saved initial
state, the camera). It provides `orientation` (the hand's quaternion for one of its poses), `_drive_arm` (how its
arm follows a joint target) and `_place` (the bodies of a layout); `reset`, `command`, `inverse_kinematics`,
`joint_positions`, `tcp_pose`, `render`, `chain_agreement` (the chain against the robot's pixels), `observe` and
`close` are shared.
"""

from __future__ import annotations

import tempfile
from collections.abc import Sequence
from pathlib import Path

import numpy as np
import torch

from vkt_chain import Camera, ChainAgreement, KinematicChain, chain_agreement
from vkt_core.interfaces import Observation

NEAR, FAR = 0.05, 4.0  # the camera's clipping planes, metres
OCCLUSION_MARGIN = 0.01  # metres: a chain point is hidden where the depth buffer shows a surface this much nearer
SETTLE_SUBSTEPS = 24  # physics steps of the move home at every reset


def check_scene_config(config, positive: Sequence[str]) -> None:
    """The settings every PyBullet scene's config has, checked: the fields `positive` are positive integers, and
    the camera (camera_fovy, camera_eye, camera_target) is a real one; a ValueError names the field."""
    name = type(config).__name__
    for field in positive:
        value = getattr(config, field)
        if not isinstance(value, int) or value < 1:
            raise ValueError(f"{name}.{field} must be a positive integer, got {value!r}")
    if not 1.0 <= config.camera_fovy <= 170.0:
        raise ValueError(f"{name}.camera_fovy must be in [1, 170] degrees, got {config.camera_fovy}")
    for field in ("camera_eye", "camera_target"):
        if len(getattr(config, field)) != 3:
            raise ValueError(f"{name}.{field} must be three numbers (x, y, z), got {getattr(config, field)!r}")
    if tuple(config.camera_eye) == tuple(config.camera_target):
        raise ValueError(f"{name}.camera_eye and camera_target must differ")


class PybulletScene:
    """The shared part of a PyBullet scene (see the module docstring). `config` has width, height, camera_eye,
    camera_target, camera_fovy, physics_hz, substeps, ik_iterations and render."""

    camera_name: str  # the camera's name in observations
    finger_open: float  # each finger's position target when open (closed: 0), also at home
    finger_force: float  # newtons, each finger
    home_pose: np.ndarray  # the hand's pose at every reset, in the scene's own pose convention
    # set by the subclass before `_finish`
    robot: int  # the arm's body
    arm_joints: Sequence[int]
    finger_joints: Sequence[int]
    tcp_link: int  # the tool centre, between the finger pads
    lower: Sequence[float]  # limits and the IK null-space rest posture, of the arm's joints then the fingers'
    upper: Sequence[float]
    rest: Sequence[float]

    def __init__(self, config, prefix: str):
        import pybullet
        import pybullet_data

        self.config, self.pb = config, pybullet
        pb = pybullet
        self.client = pb.connect(pb.DIRECT)
        self.kw = kw = {"physicsClientId": self.client}
        self._files = tempfile.TemporaryDirectory(prefix=prefix)
        self.folder = Path(self._files.name)  # for the URDF files the scene writes
        pb.setAdditionalSearchPath(pybullet_data.getDataPath(), **kw)
        pb.setGravity(0, 0, -9.81, **kw)
        pb.setTimeStep(1.0 / config.physics_hz, **kw)
        # contact pairs in a fixed order, so that a restored state steps as it did the first time, whatever ran before
        pb.setPhysicsEngineParameter(deterministicOverlappingPairs=1, **kw)
        floor = pb.createVisualShape(pb.GEOM_BOX, halfExtents=[2, 2, 0.01], rgbaColor=[0.55, 0.56, 0.6, 1], **kw)
        pb.createMultiBody(0, -1, floor, [0, 0, -0.75], **kw)
        self._black = np.zeros((config.height, config.width, 3), dtype=np.uint8)

    def _finish(self) -> None:
        """After the bodies are loaded: the home posture, the initial state every reset restores, the camera."""
        self.home = self._solve_home()
        self._initial = self.pb.saveState(**self.kw)
        self._camera = self._make_camera()

    @property
    def joints(self) -> list[int]:
        return [*self.arm_joints, *self.finger_joints]

    # --- to provide -----------------------------------------------------------------------------------------
    def orientation(self, pose: np.ndarray) -> Sequence[float]:
        """The hand's quaternion (x, y, z, w) at `pose`, whose first three numbers are the tool centre's position."""
        raise NotImplementedError

    def _drive_arm(self, q: np.ndarray) -> None:
        """Set the arm's joint motors towards `q` (7,)."""
        raise NotImplementedError

    def _place(self, layout) -> None:
        """Put the scene's bodies where `layout` says (after the initial state is restored, the arm at home)."""
        raise NotImplementedError

    # --- reset ----------------------------------------------------------------------------------------------
    def reset(self, layout) -> None:
        """The initial state with the arm at home and the bodies of `layout`, settled by a move home."""
        pb, kw = self.pb, self.kw
        pb.restoreState(self._initial, **kw)
        for joint, value in zip(self.joints, self.home, strict=True):
            pb.resetJointState(self.robot, joint, value, **kw)
        self._place(layout)
        self.command(self.home_pose, gripper_open=True, substeps=SETTLE_SUBSTEPS)

    def _solve_home(self) -> tuple[float, ...]:
        for joint, value in zip(self.joints, self.rest, strict=True):
            self.pb.resetJointState(self.robot, joint, value, **self.kw)
        q = self.inverse_kinematics(self.home_pose, iterations=4)
        return (*q, self.finger_open, self.finger_open)

    # --- control --------------------------------------------------------------------------------------------
    def inverse_kinematics(self, pose: np.ndarray, iterations: int = 1) -> np.ndarray:
        """Arm joint positions (7,) that put the tool centre at `pose`, from the current joints. With `iterations`
        > 1 the solve repeats from its last solution (it converges for far targets); the joints are restored after."""
        pb, kw = self.pb, self.kw
        lower, upper = list(self.lower), list(self.upper)
        ranges = [hi - lo for lo, hi in zip(lower, upper, strict=True)]
        position, orientation = list(pose[:3]), self.orientation(pose)
        saved = [pb.getJointState(self.robot, j, **kw)[0] for j in self.arm_joints]
        q = np.array(saved)
        for _ in range(iterations):
            solution = pb.calculateInverseKinematics(
                self.robot, self.tcp_link, position, orientation, lower, upper, ranges, list(self.rest),
                maxNumIterations=self.config.ik_iterations, residualThreshold=1e-5, **kw,
            )  # fmt: skip
            q = np.array(solution[: len(self.arm_joints)])
            if iterations > 1:
                for joint, value in zip(self.arm_joints, q, strict=True):
                    pb.resetJointState(self.robot, joint, value, **kw)
        if iterations > 1:
            for joint, value in zip(self.arm_joints, saved, strict=True):
                pb.resetJointState(self.robot, joint, value, **kw)
        return q

    def command(self, pose: np.ndarray, gripper_open: bool, substeps: int | None = None) -> None:
        """Drive the arm towards the joint solution of `pose` and the fingers open or closed, then simulate
        `substeps` physics steps (default: the config's)."""
        self._drive_arm(self.inverse_kinematics(pose))
        width = self.finger_open if gripper_open else 0.0
        self.pb.setJointMotorControlArray(
            self.robot,
            self.finger_joints,
            self.pb.POSITION_CONTROL,
            targetPositions=[width, width],
            forces=[self.finger_force, self.finger_force],
            **self.kw,
        )
        self._simulate(substeps or self.config.substeps)

    def _simulate(self, substeps: int) -> None:
        for _ in range(substeps):
            self.pb.stepSimulation(**self.kw)

    # --- state ----------------------------------------------------------------------------------------------
    def joint_positions(self) -> np.ndarray:
        """(9,) the arm's joints then the fingers', the order of the environment's vkt_chain robot spec."""
        return np.array([s[0] for s in self.pb.getJointStates(self.robot, self.joints, **self.kw)])

    def tcp_pose(self) -> tuple[np.ndarray, np.ndarray]:
        """The tool centre's position (3,) and orientation (4,) quaternion x, y, z, w, world."""
        state = self.pb.getLinkState(self.robot, self.tcp_link, computeForwardKinematics=True, **self.kw)
        return np.array(state[4]), np.array(state[5])

    # --- camera ---------------------------------------------------------------------------------------------
    def _make_camera(self) -> tuple[list[float], list[float], Camera]:
        pb, c = self.pb, self.config
        view = pb.computeViewMatrix(c.camera_eye, c.camera_target, [0, 0, 1], **self.kw)
        projection = pb.computeProjectionMatrixFOV(c.camera_fovy, c.width / c.height, NEAR, FAR, **self.kw)
        camera = Camera.from_pybullet(view, projection, c.width, c.height, name=self.camera_name, tiny_renderer=True)
        return view, projection, camera

    @property
    def camera(self) -> Camera:
        return self._camera[2]

    def render(self, segmentation: bool = False) -> tuple[np.ndarray, np.ndarray | None, np.ndarray | None]:
        """RGB (H, W, 3) uint8 and, with `segmentation`, the body-id mask and the depth buffer (metres)."""
        pb, c = self.pb, self.config
        view, projection, _ = self._camera
        _, _, rgb, depth, seg = pb.getCameraImage(
            c.width,
            c.height,
            view,
            projection,
            shadow=0,
            renderer=pb.ER_TINY_RENDERER,
            flags=0 if segmentation else pb.ER_NO_SEGMENTATION_MASK,
            **self.kw,
        )
        image = np.asarray(rgb, dtype=np.uint8).reshape(c.height, c.width, 4)[..., :3].copy()
        if not segmentation:
            return image, None, None
        z = np.asarray(depth, dtype=np.float64).reshape(c.height, c.width)
        return image, np.asarray(seg).reshape(c.height, c.width), FAR * NEAR / (FAR - (FAR - NEAR) * z)

    def chain_agreement(
        self, chain: KinematicChain, joint_positions: np.ndarray, n_points: int = 100
    ) -> ChainAgreement:
        """How `chain`'s points, of the arm at `joint_positions`, fall on the robot's pixels of a segmentation
        render of the current state in the scene's camera: on the robot at their own pixel, or hidden where the
        depth buffer shows a surface more than OCCLUSION_MARGIN nearer than the point, or off the robot."""
        points = chain.points_3d(torch.from_numpy(np.asarray(joint_positions)), n_points=n_points)
        projection = self.camera.project(points)
        _, segmentation, depth = self.render(segmentation=True)
        robot = segmentation & ((1 << 24) - 1) == self.robot  # PyBullet packs the link index above bit 24
        return chain_agreement(
            projection.pixels.numpy(),
            robot,
            visible=projection.visible.numpy(),
            depth=projection.depth.numpy(),
            depth_render=depth,
            tolerance_px=0,
            depth_margin=OCCLUSION_MARGIN,
        )

    def observe(self, instruction: str, step: int) -> Observation:
        """The observation of the current state: the camera's image (black, one shared array, when the config
        does not `render`: for oracle and expert checks), the placed camera and the joint positions."""
        image = self.render()[0] if self.config.render else self._black
        name = self.camera_name
        return Observation({name: image}, {name: self.camera}, self.joint_positions(), instruction, step)

    def close(self) -> None:
        if self.client is not None:
            self.pb.disconnect(**self.kw)
            self.client = None
            self._files.cleanup()
