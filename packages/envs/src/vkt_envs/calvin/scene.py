"""The PyBullet world of the Calvin-protocol tabletop: the Panda at the origin, the desk, three blocks, one camera.

The scene knows physics and pixels, not tasks: it resets to a seeded layout, moves the hand to an end-effector
pose by inverse kinematics, toggles the LED on each press of the button, reports a `SceneState` snapshot (what
the task oracle compares) and renders the static camera (the arm, the camera and rendering: `PybulletScene`).
"""

from __future__ import annotations

import logging
import re
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from vkt_envs.calvin import layout
from vkt_envs.calvin.config import CalvinConfig
from vkt_envs.pybullet_scene import PybulletScene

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


class CalvinScene(PybulletScene):
    camera_name = "static"
    finger_open, finger_force = 0.04, 40.0
    home_pose = np.array([*HOME_TCP, *TOP_DOWN])
    arm_joints, finger_joints, tcp_link = ARM_JOINTS, FINGER_JOINTS, TCP_LINK
    lower, upper, rest = LOWER, UPPER, REST

    def __init__(self, config: CalvinConfig):
        import pybullet_data

        super().__init__(config, prefix="vkt_calvin_")
        pb, kw, folder = self.pb, self.kw, self.folder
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
        self._finish()
        self.led = False
        self._pressed = False

    # --- reset ----------------------------------------------------------------------------------------------
    def _place(self, start: layout.InitialState) -> None:
        """The layout `start` (see `layout.initial_state`): fixtures, blocks and the LED."""
        pb, kw = self.pb, self.kw
        for name, value in (("drawer", start.drawer), ("slider", start.slider), ("switch", start.switch)):
            pb.resetJointState(self.desk, self.links[name], value, **kw)
        pb.resetJointState(self.desk, self.links["button"], 0.0, **kw)
        for color, (x, y, yaw) in start.blocks.items():
            z = layout.BLOCKS[color].size[2] / 2 + 1e-3
            pb.resetBasePositionAndOrientation(
                self.blocks[color], [x, y, z], pb.getQuaternionFromEuler([0, 0, yaw]), **kw
            )
        self.led, self._pressed = start.led, False

    # --- control --------------------------------------------------------------------------------------------
    def orientation(self, pose: np.ndarray) -> Sequence[float]:
        """pose = (x, y, z, roll, pitch, yaw): the hand's Euler angles, PyBullet's convention."""
        return self.pb.getQuaternionFromEuler(pose[3:6])

    def _drive_arm(self, q: np.ndarray) -> None:
        self.pb.setJointMotorControlArray(
            self.robot,
            ARM_JOINTS,
            self.pb.POSITION_CONTROL,
            targetPositions=q,
            forces=ARM_FORCES,
            positionGains=[self.config.position_gain] * 7,
            **self.kw,
        )

    def _simulate(self, substeps: int) -> None:
        """The physics steps, toggling the LED on each press of the button, then the lights' colours."""
        pb, kw = self.pb, self.kw
        for _ in range(substeps):
            pb.stepSimulation(**kw)
            pressed = pb.getJointState(self.desk, self.links["button"], **kw)[0] < layout.BUTTON_PRESSED
            if pressed and not self._pressed:
                self.led = not self.led
            self._pressed = pressed
        self._update_lights()

    def _update_lights(self) -> None:
        pb, kw = self.pb, self.kw
        bulb = pb.getJointState(self.desk, self.links["switch"], **kw)[0] > 0
        pb.changeVisualShape(
            self.desk, self.links["led"], rgbaColor=layout.LED_ON if self.led else layout.LED_OFF, **kw
        )
        pb.changeVisualShape(self.desk, self.links["bulb"], rgbaColor=layout.BULB_ON if bulb else layout.BULB_OFF, **kw)

    # --- state ----------------------------------------------------------------------------------------------
    def snapshot(self) -> SceneState:
        pb, kw = self.pb, self.kw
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
