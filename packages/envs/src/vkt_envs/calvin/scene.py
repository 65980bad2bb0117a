"""The PyBullet world of the Calvin-protocol tabletop: the Panda at the origin, the desk, three blocks, one camera.

The scene knows physics and pixels, not tasks: it resets to a seeded layout, moves the hand to an end-effector
pose by inverse kinematics, toggles the LED on each press of the button, reports a `SceneState` snapshot (what
the task oracle compares) and renders the static camera.
"""

from __future__ import annotations

import logging
import re
import tempfile
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from vkt_chain import Camera
from vkt_envs.calvin import layout
from vkt_envs.calvin.config import CalvinConfig
from vkt_envs.pybullet_ik import solve_arm_ik

log = logging.getLogger(__name__)

ARM_JOINTS = tuple(range(7))  # panda_joint1..7 in pybullet_data's panda.urdf
FINGER_JOINTS = (9, 10)  # panda_finger_joint1/2
TCP_LINK = 11  # panda_grasptarget, 10.5 cm beyond the hand, between the finger pads
FINGER_LINKS = (9, 10)
ARM_FORCES = (87.0, 87.0, 87.0, 87.0, 12.0, 12.0, 12.0)
LOWER = (-2.9, -1.76, -2.9, -3.07, -2.9, -0.02, -2.9, 0.0, 0.0)
UPPER = (2.9, 1.76, 2.9, -0.07, 2.9, 3.75, 2.9, 0.04, 0.04)
REST = (0.0, 0.2, 0.0, -2.2, 0.0, 2.4, 0.785, 0.04, 0.04)  # IK null-space rest posture: elbow up, hand down
HOME_TCP = (0.38, 0.0, 0.30)  # where the hand waits, pointing down, at every reset
TOP_DOWN = (np.pi, 0.0, 0.0)  # roll, pitch, yaw of a downward hand whose fingers close along world y


def panda_urdf(data_path: str, meshes: str) -> str:
    """pybullet_data's panda.urdf with absolute mesh paths; `meshes="collision"` draws the convex collision
    meshes (about 200 triangles a link instead of 10,000: the tiny renderer is 8x faster at 200 x 200)."""
    text = (Path(data_path) / "franka_panda" / "panda.urdf").read_text()
    if meshes == "collision":
        text = text.replace("meshes/visual/", "meshes/collision/")
    return re.sub(r'filename="(package://)?meshes/', f'filename="{data_path}/franka_panda/meshes/', text)


@dataclass(frozen=True)
class BlockState:
    position: np.ndarray  # (3,) centre, world
    orientation: np.ndarray  # (4,) quaternion x, y, z, w
    grasped: bool  # touched by both fingers
    on: str | None  # the block it rests on, if any
    in_drawer: bool
    on_table: bool  # resting on the desk top


@dataclass(frozen=True)
class SceneState:
    """Everything the task oracle compares between the start and the end of a subtask."""

    drawer: float  # joint position, metres pulled out
    slider: float  # joint position, metres to the left
    switch: float  # lever angle, radians (forward > 0)
    button: float  # joint position (pressed < 0)
    led: bool
    bulb: bool
    blocks: dict[str, BlockState]
    tcp: np.ndarray  # (3,) hand position
    gripper: float  # finger opening, metres (sum of both fingers)

    @property
    def holding(self) -> str | None:
        held = [c for c, b in self.blocks.items() if b.grasped and not b.on_table and b.on is None]
        return held[0] if held else None


class CalvinScene:
    def __init__(self, config: CalvinConfig):
        import pybullet
        import pybullet_data

        self.config = config
        self.pb = pb = pybullet
        self.client = pb.connect(pb.DIRECT)
        self._files = tempfile.TemporaryDirectory(prefix="vkt_calvin_")
        folder = Path(self._files.name)
        kw = {"physicsClientId": self.client}
        pb.setAdditionalSearchPath(pybullet_data.getDataPath(), **kw)
        pb.setGravity(0, 0, -9.81, **kw)
        pb.setTimeStep(1.0 / config.physics_hz, **kw)
        floor = pb.createVisualShape(pb.GEOM_BOX, halfExtents=[2, 2, 0.01], rgbaColor=[0.55, 0.56, 0.6, 1], **kw)
        pb.createMultiBody(0, -1, floor, [0, 0, -0.75], **kw)
        panda = folder / "panda.urdf"
        panda.write_text(panda_urdf(pybullet_data.getDataPath(), config.robot_meshes))
        self.robot = pb.loadURDF(str(panda), [0, 0, 0], useFixedBase=True, **kw)
        if config.robot_meshes == "collision":  # coarse meshes carry no colours: Franka's white and grey
            for link in range(-1, pb.getNumJoints(self.robot, **kw)):
                rgba = (0.25, 0.25, 0.27, 1) if link >= 7 else (0.92, 0.92, 0.92, 1)
                pb.changeVisualShape(self.robot, link, rgbaColor=rgba, **kw)
        (folder / "desk.urdf").write_text(layout.desk_urdf())
        self.desk = pb.loadURDF(str(folder / "desk.urdf"), [0, 0, 0], useFixedBase=True, **kw)
        self.links = {
            pb.getJointInfo(self.desk, i, **kw)[12].decode(): i for i in range(pb.getNumJoints(self.desk, **kw))
        }
        self.blocks: dict[str, int] = {}
        for color, shape in layout.BLOCKS.items():
            path = folder / f"{color}_block.urdf"
            path.write_text(layout.block_urdf(shape))
            self.blocks[color] = pb.loadURDF(str(path), [0.5, 0.0, 0.5], **kw)
        for finger in FINGER_LINKS:
            pb.changeDynamics(self.robot, finger, lateralFriction=1.5, spinningFriction=0.01, **kw)
        for name in ("drawer", "slider", "switch"):  # joint friction, so that fixtures stay where they are left
            pb.setJointMotorControl2(
                self.desk, self.links[name], pb.VELOCITY_CONTROL, targetVelocity=0, force=4.0, **kw
            )
        pb.setJointMotorControl2(self.desk, self.links["button"], pb.POSITION_CONTROL, 0.0, force=6.0, **kw)
        self.home = self._solve_home()
        self._initial = pb.saveState(**kw)
        self.led = False
        self._pressed = False
        self._camera = self._make_camera()

    # --- reset ----------------------------------------------------------------------------------------------
    def reset(self, start: layout.InitialState) -> None:
        """The layout `start` (see `layout.initial_state`), settled by a few physics steps with the hand at home."""
        pb, kw = self.pb, {"physicsClientId": self.client}
        pb.restoreState(self._initial, **kw)
        for joint, value in zip((*ARM_JOINTS, *FINGER_JOINTS), self.home, strict=True):
            pb.resetJointState(self.robot, joint, value, **kw)
        for name, value in (("drawer", start.drawer), ("slider", start.slider), ("switch", start.switch)):
            pb.resetJointState(self.desk, self.links[name], value, **kw)
        pb.resetJointState(self.desk, self.links["button"], 0.0, **kw)
        for color, (x, y, yaw) in start.blocks.items():
            z = layout.BLOCKS[color].size[2] / 2 + 1e-3
            pb.resetBasePositionAndOrientation(
                self.blocks[color], [x, y, z], pb.getQuaternionFromEuler([0, 0, yaw]), **kw
            )
        self.led, self._pressed = start.led, False
        self.command(np.array([*HOME_TCP, *TOP_DOWN]), gripper_open=True, substeps=24)

    def _solve_home(self) -> tuple[float, ...]:
        pb, kw = self.pb, {"physicsClientId": self.client}
        for joint, value in zip((*ARM_JOINTS, *FINGER_JOINTS), REST, strict=True):
            pb.resetJointState(self.robot, joint, value, **kw)
        q = self.inverse_kinematics(np.array([*HOME_TCP, *TOP_DOWN]), iterations=4)
        return (*q, 0.04, 0.04)

    # --- control --------------------------------------------------------------------------------------------
    def inverse_kinematics(self, pose: np.ndarray, iterations: int = 1) -> np.ndarray:
        """Arm joint positions (7,) that put the hand at pose = (x, y, z, roll, pitch, yaw), from the current ones."""
        orientation = self.pb.getQuaternionFromEuler(pose[3:6])
        return solve_arm_ik(
            self.pb, self.client, self.robot, TCP_LINK, ARM_JOINTS, pose[:3], orientation, LOWER, UPPER, REST,
            self.config.ik_iterations, iterations,
        )  # fmt: skip

    def command(self, pose: np.ndarray, gripper_open: bool, substeps: int | None = None) -> None:
        """Drive the arm towards the joint solution of `pose` and the fingers open or closed, then simulate."""
        pb, kw = self.pb, {"physicsClientId": self.client}
        q = self.inverse_kinematics(pose)
        pb.setJointMotorControlArray(
            self.robot,
            ARM_JOINTS,
            pb.POSITION_CONTROL,
            targetPositions=q,
            forces=ARM_FORCES,
            positionGains=[self.config.position_gain] * 7,
            **kw,
        )
        width = 0.04 if gripper_open else 0.0
        pb.setJointMotorControlArray(
            self.robot, FINGER_JOINTS, pb.POSITION_CONTROL, targetPositions=[width, width], forces=[40.0, 40.0], **kw
        )
        for _ in range(substeps or self.config.substeps):
            pb.stepSimulation(**kw)
            pressed = pb.getJointState(self.desk, self.links["button"], **kw)[0] < layout.BUTTON_PRESSED
            if pressed and not self._pressed:
                self.led = not self.led
            self._pressed = pressed
        self._update_lights()

    def _update_lights(self) -> None:
        pb, kw = self.pb, {"physicsClientId": self.client}
        bulb = pb.getJointState(self.desk, self.links["switch"], **kw)[0] > 0
        pb.changeVisualShape(
            self.desk, self.links["led"], rgbaColor=layout.LED_ON if self.led else layout.LED_OFF, **kw
        )
        pb.changeVisualShape(self.desk, self.links["bulb"], rgbaColor=layout.BULB_ON if bulb else layout.BULB_OFF, **kw)

    # --- state ----------------------------------------------------------------------------------------------
    def joint_positions(self) -> np.ndarray:
        """(9,) in vkt_chain's panda order: panda_joint1..7, panda_finger_joint1, panda_finger_joint2."""
        pb, kw = self.pb, {"physicsClientId": self.client}
        return np.array([s[0] for s in pb.getJointStates(self.robot, [*ARM_JOINTS, *FINGER_JOINTS], **kw)])

    def tcp_pose(self) -> tuple[np.ndarray, np.ndarray]:
        pb, kw = self.pb, {"physicsClientId": self.client}
        state = pb.getLinkState(self.robot, TCP_LINK, computeForwardKinematics=True, **kw)
        return np.array(state[4]), np.array(state[5])

    def snapshot(self) -> SceneState:
        pb, kw = self.pb, {"physicsClientId": self.client}
        joint = {
            n: pb.getJointState(self.desk, self.links[n], **kw)[0] for n in ("drawer", "slider", "switch", "button")
        }
        (x0, x1), (y0, y1), _ = layout.drawer_interior(joint["drawer"])
        blocks = {}
        for color, body in self.blocks.items():
            position, orientation = (np.array(v) for v in pb.getBasePositionAndOrientation(body, **kw))
            fingers = {c[4] for c in pb.getContactPoints(body, self.robot, **kw)}
            on = [
                other
                for other, b in self.blocks.items()
                if b != body and any(c[7][2] > 0.5 for c in pb.getContactPoints(body, b, **kw))  # normal from b up
            ]
            table = [c for c in pb.getContactPoints(body, self.desk, -1, -1, **kw) if c[7][2] > 0.5]
            inside = x0 < position[0] < x1 and y0 < position[1] < y1 and position[2] < layout.DRAWER_WALL_TOP + 0.02
            blocks[color] = BlockState(
                position,
                orientation,
                set(FINGER_LINKS) <= fingers,
                on[0] if on else None,
                inside,
                bool(table) and abs(position[2] - layout.BLOCKS[color].size[2] / 2) < 0.02,
            )
        tcp, _ = self.tcp_pose()
        fingers = self.joint_positions()[7:]
        return SceneState(
            joint["drawer"],
            joint["slider"],
            joint["switch"],
            joint["button"],
            self.led,
            joint["switch"] > 0,
            blocks,
            tcp,
            float(fingers.sum()),
        )

    # --- camera ---------------------------------------------------------------------------------------------
    def _make_camera(self) -> tuple[list[float], list[float], Camera]:
        pb, c = self.pb, self.config
        view = pb.computeViewMatrix(c.camera_eye, c.camera_target, [0, 0, 1], physicsClientId=self.client)
        projection = pb.computeProjectionMatrixFOV(
            c.camera_fovy, c.width / c.height, 0.05, 4.0, physicsClientId=self.client
        )
        camera = Camera.from_pybullet(view, projection, c.width, c.height, name="static", tiny_renderer=True)
        return view, projection, camera

    @property
    def camera(self) -> Camera:
        return self._camera[2]

    def render(self, segmentation: bool = False) -> tuple[np.ndarray, np.ndarray | None, np.ndarray | None]:
        """RGB (H, W, 3) uint8 and, with `segmentation`, the body-id mask and the depth buffer (metres)."""
        pb, c = self.pb, self.config
        view, projection, _ = self._camera
        flags = 0 if segmentation else pb.ER_NO_SEGMENTATION_MASK
        _, _, rgb, depth, seg = pb.getCameraImage(
            c.width,
            c.height,
            view,
            projection,
            shadow=0,
            renderer=pb.ER_TINY_RENDERER,
            flags=flags,
            physicsClientId=self.client,
        )
        image = np.asarray(rgb, dtype=np.uint8).reshape(c.height, c.width, 4)[..., :3].copy()
        if not segmentation:
            return image, None, None
        near, far = 0.05, 4.0
        z = np.asarray(depth, dtype=np.float64).reshape(c.height, c.width)
        metres = far * near / (far - (far - near) * z)
        return image, np.asarray(seg).reshape(c.height, c.width), metres

    def close(self) -> None:
        if self.client is not None:
            self.pb.disconnect(physicsClientId=self.client)
            self.client = None
            self._files.cleanup()
