"""The PyBullet world of the Kuka pick-and-place: the iiwa + WSG50 at the origin, a table, objects and two boxes.

A seeded layout places both containers and the objects (the one to move plus distractors) at random,
non-overlapping places within the arm's reach. The scene moves the tool centre to a top-down pose by inverse
kinematics, opens and closes the gripper, and renders the one camera.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from vkt_chain import load_robot_spec
from vkt_envs.kuka import robot as kuka_robot
from vkt_envs.kuka.config import KukaConfig
from vkt_envs.kuka.objects import CONTAINERS, OBJECTS
from vkt_envs.pybullet_scene import PybulletScene

TABLE_X, TABLE_Y, TABLE_THICKNESS = (0.25, 0.95), (-0.6, 0.6), 0.04
PLACE_X, PLACE_Y, REACH = (0.38, 0.76), (-0.46, 0.46), 0.72  # where things are put: x, y range and radius
HOME = (0.45, 0.0, 0.45)
REST = (0.0, 0.45, 0.0, -1.6, 0.0, 1.1, 0.0, 0.03, 0.03)  # IK null-space posture: elbow up, hand down


@dataclass(frozen=True)
class Layout:
    containers: dict[str, tuple[float, float]]  # key -> centre x, y
    objects: dict[str, tuple[float, float, float]]  # key -> x, y, yaw


def draw_layout(seed: int, target: str, distractors: int) -> Layout:
    """Both containers and `target` plus `distractors` other objects, at random free places (a pure function)."""
    rng = np.random.default_rng(seed)
    others = [k for k in OBJECTS if k != target]
    chosen = [target, *(others[i] for i in rng.permutation(len(others))[:distractors])]
    for _ in range(1000):
        placed: list[tuple[float, float, float]] = []  # x, y, radius
        containers, objects = {}, {}
        for key in [*CONTAINERS, *chosen]:
            radius = (CONTAINERS[key].inner / 2 + 0.03) * np.sqrt(2) if key in CONTAINERS else OBJECTS[key].footprint
            for _ in range(200):
                x, y = rng.uniform(*PLACE_X), rng.uniform(*PLACE_Y)
                if np.hypot(x, y) <= REACH and all(
                    np.hypot(x - px, y - py) >= radius + r + 0.03 for px, py, r in placed
                ):
                    break
            else:
                break
            placed.append((x, y, radius))
            if key in CONTAINERS:
                containers[key] = (x, y)
            else:
                objects[key] = (x, y, rng.uniform(-np.pi, np.pi))
        if len(objects) == len(chosen):
            return Layout(containers, objects)
    raise RuntimeError(f"kuka: no free layout found for seed {seed}")


class KukaScene(PybulletScene):
    camera_name = "front"
    finger_open, finger_force = kuka_robot.STROKE * 0.9, 60.0
    home_pose = np.array([*HOME, 0.0])
    rest = REST

    def __init__(self, config: KukaConfig):
        super().__init__(config, prefix="vkt_kuka_")
        pb, kw = self.pb, self.kw
        half = [(TABLE_X[1] - TABLE_X[0]) / 2, (TABLE_Y[1] - TABLE_Y[0]) / 2, TABLE_THICKNESS / 2]
        table = [sum(TABLE_X) / 2, sum(TABLE_Y) / 2, -TABLE_THICKNESS / 2]
        self.table = pb.createMultiBody(
            0,
            pb.createCollisionShape(pb.GEOM_BOX, halfExtents=half, **kw),
            pb.createVisualShape(pb.GEOM_BOX, halfExtents=half, rgbaColor=[0.62, 0.47, 0.33, 1], **kw),
            table,
            **kw,
        )
        urdf = kuka_robot.simulator_urdf(self.folder)
        self.robot = pb.loadURDF(str(urdf), [0, 0, 0], useFixedBase=True, **kw)
        joints = {pb.getJointInfo(self.robot, i, **kw)[1].decode(): i for i in range(pb.getNumJoints(self.robot, **kw))}
        links = {pb.getJointInfo(self.robot, i, **kw)[12].decode(): i for i in range(pb.getNumJoints(self.robot, **kw))}
        self.arm_joints = [joints[j] for j in kuka_robot.ARM_JOINTS]
        self.finger_joints = [joints[j] for j in kuka_robot.FINGER_JOINTS]
        self.finger_links = {links["wsg50_finger_left"], links["wsg50_finger_right"]}
        self.tcp_link = links["wsg50_tcp"]
        movable = [
            i
            for i in range(pb.getNumJoints(self.robot, **kw))
            if pb.getJointInfo(self.robot, i, **kw)[2] != pb.JOINT_FIXED
        ]
        if movable != self.joints:
            raise RuntimeError(f"kuka: unexpected joint order in {urdf}: {movable}")
        limits = [pb.getJointInfo(self.robot, i, **kw)[8:10] for i in movable]
        self.lower, self.upper = [lo for lo, _ in limits], [hi for _, hi in limits]
        for link in self.finger_links:
            pb.changeDynamics(self.robot, link, lateralFriction=2.0, spinningFriction=0.02, **kw)
        self.containers = {key: self._make_container(c) for key, c in CONTAINERS.items()}
        self.objects = {key: self._make_object(o) for key, o in OBJECTS.items()}
        self._finish()

    # --- bodies ---------------------------------------------------------------------------------------------
    def _make_container(self, c) -> int:
        pb, kw = self.pb, self.kw
        h, w, s = c.height, c.wall, c.inner / 2 + c.wall
        boxes = [((0, 0, w / 2), (s, s, w / 2))]  # floor
        for dx, dy in ((1, 0), (-1, 0), (0, 1), (0, -1)):
            centre = (dx * (s - w / 2), dy * (s - w / 2), h / 2)
            half = (w / 2 if dx else s, w / 2 if dy else s, h / 2)
            boxes.append((centre, half))
        collision = pb.createCollisionShapeArray(
            [pb.GEOM_BOX] * 5, halfExtents=[b[1] for b in boxes], collisionFramePositions=[b[0] for b in boxes], **kw
        )
        visual = pb.createVisualShapeArray(
            [pb.GEOM_BOX] * 5,
            halfExtents=[b[1] for b in boxes],
            visualFramePositions=[b[0] for b in boxes],
            rgbaColors=[c.rgba] * 5,
            **kw,
        )
        return pb.createMultiBody(0, collision, visual, [0, 0, -5], **kw)

    def _make_object(self, o) -> int:
        pb, kw = self.pb, self.kw
        sx, sy, sz = o.size
        if o.kind in ("box", "bottle"):
            body = sz * (0.85 if o.kind == "bottle" else 1.0)
            shapes = [(pb.GEOM_BOX, {"halfExtents": [sx / 2, sy / 2, body / 2]}, (0, 0, body / 2 - sz / 2))]
            if o.kind == "bottle":  # the cap
                shapes.append(
                    (pb.GEOM_CYLINDER, {"radius": 0.013, "height": sz - body}, (0, 0, sz / 2 - (sz - body) / 2))
                )
        elif o.kind == "cylinder":
            shapes = [(pb.GEOM_CYLINDER, {"radius": sx / 2, "height": sz}, (0, 0, 0))]
        else:
            shapes = [(pb.GEOM_SPHERE, {"radius": sx / 2}, (0, 0, 0))]
        collisions, visuals = [], []
        for kind, size, offset in shapes:
            collisions.append(pb.createCollisionShape(kind, collisionFramePosition=offset, **size, **kw))
            visual_size = {"length" if k == "height" else k: v for k, v in size.items()}
            visuals.append(
                pb.createVisualShape(kind, visualFramePosition=offset, rgbaColor=o.rgba, **visual_size, **kw)
            )
        if len(shapes) == 1:
            body = pb.createMultiBody(o.mass, collisions[0], visuals[0], [0, 0, -5], **kw)
        else:  # the cap as a fixed link
            body = pb.createMultiBody(
                o.mass * 0.9,
                collisions[0],
                visuals[0],
                [0, 0, -5],
                linkMasses=[o.mass * 0.1],
                linkCollisionShapeIndices=[collisions[1]],
                linkVisualShapeIndices=[visuals[1]],
                linkPositions=[(0, 0, 0)],
                linkOrientations=[(0, 0, 0, 1)],
                linkInertialFramePositions=[(0, 0, 0)],
                linkInertialFrameOrientations=[(0, 0, 0, 1)],
                linkParentIndices=[0],
                linkJointTypes=[pb.JOINT_FIXED],
                linkJointAxis=[(0, 0, 1)],
                **kw,
            )
        rolling = 0.002 if o.kind in ("sphere", "cylinder") else 0.0
        pb.changeDynamics(body, -1, lateralFriction=1.0, spinningFriction=0.002, rollingFriction=rolling, **kw)
        return body

    # --- reset and control ----------------------------------------------------------------------------------
    def _place(self, layout: Layout) -> None:
        """Both containers and the layout's objects where it says; every other object off the table."""
        pb, kw = self.pb, self.kw
        for key, body in self.containers.items():
            x, y = layout.containers.get(key, (0.0, 3.0))
            pb.resetBasePositionAndOrientation(body, [x, y, 0.0], [0, 0, 0, 1], **kw)
        for i, (key, body) in enumerate(self.objects.items()):
            if key in layout.objects:
                x, y, yaw = layout.objects[key]
                z = OBJECTS[key].size[2] / 2 + 1e-3
            else:  # off the table, out of sight
                x, y, z, yaw = -2.0, 3.0 + 0.3 * i, 0.1, 0.0
            pb.resetBasePositionAndOrientation(body, [x, y, z], pb.getQuaternionFromEuler([0, 0, yaw]), **kw)

    def orientation(self, pose: np.ndarray) -> Sequence[float]:
        """pose = (x, y, z, yaw): a top-down tool turned by yaw."""
        return self.pb.getQuaternionFromEuler([np.pi, 0.0, pose[3]])

    def _drive_arm(self, q: np.ndarray) -> None:
        pb, kw = self.pb, self.kw
        for joint, target in zip(self.arm_joints, q, strict=True):  # speed-limited, so that a far target is no blow
            pb.setJointMotorControl2(
                self.robot, joint, pb.POSITION_CONTROL, target, force=300.0, positionGain=0.3, maxVelocity=2.0, **kw
            )

    # --- state ----------------------------------------------------------------------------------------------
    def tcp(self) -> np.ndarray:
        return self.tcp_pose()[0]

    def tcp_yaw(self) -> float:
        x, y, z, w = self.tcp_pose()[1]
        return float(np.arctan2(2 * (w * z + x * y), 1 - 2 * (y * y + z * z)))

    def object_pose(self, key: str) -> tuple[np.ndarray, float]:
        position, orientation = self.pb.getBasePositionAndOrientation(self.objects[key], **self.kw)
        return np.array(position), float(self.pb.getEulerFromQuaternion(orientation)[2])

    def container_position(self, key: str) -> np.ndarray:
        return np.array(self.pb.getBasePositionAndOrientation(self.containers[key], **self.kw)[0])

    def grasped(self, key: str) -> bool:
        touching = {c[4] for c in self.pb.getContactPoints(self.objects[key], self.robot, **self.kw)}
        return self.finger_links <= touching

    def inside(self, key: str, container: str) -> bool:
        """The object's centre lies within the container's walls, below their top, and the gripper let go."""
        position, _ = self.object_pose(key)
        centre, shape = self.container_position(container), CONTAINERS[container]
        within = np.all(np.abs(position[:2] - centre[:2]) < shape.inner / 2)
        touching = self.pb.getContactPoints(self.objects[key], self.robot, **self.kw)
        return bool(within and position[2] < shape.height + OBJECTS[key].size[2] / 2 and not touching)


ROBOT_SPEC = "vkt_envs:kuka/assets/iiwa_wsg50.yaml"  # portable: stored in episodes, resolved where installed


def robot_spec_path() -> str:
    """The vkt_chain spec of the iiwa + WSG50 (checked to load)."""
    load_robot_spec(ROBOT_SPEC)
    return ROBOT_SPEC
