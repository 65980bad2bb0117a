"""The ACT-style scripted expert for cube transfer: end-effector waypoints on the mocap variant, replayed in joints.

As in ACT's data collection, the expert first solves the episode in the end-effector ("mocap") variant of the
scene, where each gripper link is welded to a mocap body that follows interpolated waypoints; it records the arm
joint positions that rollout produced, and the joint environment then follows that joint trajectory (the joint
targets of step t are the positions the mocap rollout reached at the end of its step t), with the gripper command
of the mocap rollout as the normalised gripper action. The cube starts where the joint environment placed it (read
from its state, so the same seed gives the same cube and the same trajectory).

The mocap variant is gym-aloha's `bimanual_viperx_end_effector_transfer_cube.xml` (gym-aloha ships it but its
factory refuses to build it), with the weld stiffened as MuJoCo 3.x needs (solimp 0.25 0.25 0.001 -> 0.9 0.95
0.001; with the shipped impedance the arms sag and the expert succeeds in 1 seed of 10). The weld's relative pose
comes from the model's reference configuration, which puts each mocap body between its gripper's fingers with
world-aligned axes: waypoints place that grasp point. The mocap bodies start where the arms' start pose puts them
(gym-aloha hard-codes those positions), so the arms do not jump at the first step.

Waypoints (steps of the 400-step episode; the right arm picks, the left receives at a meeting point in mid-air):
right: above the cube tilted 60 deg down and turned to face it along the arm (90), down to it (130), close (170),
to the meeting point (200-220), hold (290), open (320), back off (360); left: rolled 90 deg, wait clear of the
meeting point (100-220), then, aimed at where the cube actually is at step 220 in the mocap rollout, reach it
(260), close (280), hold while the right lets go, back off with it (370). Facing the cube along the arm matters:
with one fixed orientation the wrist twisted up to 0.4 rad for off-axis cubes and 4 seeds in 50 failed. Waiting
clear matters too: a left gripper sweeping in early touches the cube (gym-aloha's reward 4, a "success") and knocks
it out of the right gripper.

Measured with `benchmarks/expert_success.py aloha --episodes 50`, through the joint environment and the evaluator:
seeds 0-49: 50/50, seeds 1000-1049: 50/50 (reward 4 after 283 steps on average, at most 298). With
`terminate_on_success=False` (all 400 steps) the left gripper holds the cube in the air at step 400 in 50 of seeds
0-49.
"""

from __future__ import annotations

import itertools
import math
from dataclasses import dataclass

import numpy as np

from vkt_core.interfaces import Observation

MEETING_POINT = np.array([0.0, 0.5, 0.25])  # metres, world frame, above the table centre line
WELD_SOLIMP = (0.9, 0.95, 0.001)
OPEN, CLOSED = 1.0, 0.0
EPISODE_STEPS = 400  # the waypoints are scheduled over this many steps
HANDOVER_STEP = 220  # the right gripper holds the cube at the meeting point; the left aims its grasp


@dataclass(frozen=True)
class Waypoint:
    step: int
    position: np.ndarray  # (3,) the grasp point between the fingers (the mocap body), world frame
    orientation: np.ndarray  # (4,) quaternion (w, x, y, z) of the mocap body, world frame (identity: at rest)
    gripper: float  # normalised opening, 0 closed, 1 open


def quaternion_multiply(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    w1, x1, y1, z1 = a
    w2, x2, y2, z2 = b
    return np.array(
        [
            w1 * w2 - x1 * x2 - y1 * y2 - z1 * z2,
            w1 * x2 + x1 * w2 + y1 * z2 - z1 * y2,
            w1 * y2 - x1 * z2 + y1 * w2 + z1 * x2,
            w1 * z2 + x1 * y2 - y1 * x2 + z1 * w2,
        ]
    )


def axis_angle(axis, degrees: float) -> np.ndarray:
    half = math.radians(degrees) / 2
    return np.concatenate([[math.cos(half)], math.sin(half) * np.asarray(axis, dtype=np.float64)])


def slerp(a: np.ndarray, b: np.ndarray, t: float) -> np.ndarray:
    dot = float(np.dot(a, b))
    if dot < 0:
        b, dot = -b, -dot
    if dot > 0.9995:
        q = a + t * (b - a)
        return q / np.linalg.norm(q)
    theta = math.acos(dot)
    return (math.sin((1 - t) * theta) * a + math.sin(t * theta) * b) / math.sin(theta)


def interpolate(waypoints: list[Waypoint], step: int) -> tuple[np.ndarray, np.ndarray, float]:
    """Pose and gripper at `step`, linear between waypoints (slerp for orientation), held after the last."""
    if step >= waypoints[-1].step:
        last = waypoints[-1]
        return last.position, last.orientation, last.gripper
    for a, b in itertools.pairwise(waypoints):
        if a.step <= step < b.step:
            t = (step - a.step) / (b.step - a.step)
            position = (1 - t) * a.position + t * b.position
            return position, slerp(a.orientation, b.orientation, t), (1 - t) * a.gripper + t * b.gripper
    raise ValueError(f"step {step} precedes the first waypoint (step {waypoints[0].step})")


def offset(x: float, y: float, z: float) -> np.ndarray:
    return np.array([x, y, z])


def pick_waypoints(cube: np.ndarray, start: tuple[np.ndarray, np.ndarray], base: np.ndarray) -> list[Waypoint]:
    """The right arm's waypoints for a cube at `cube` (3,), from its mocap body's start pose (position, quaternion);
    `base` (3,) is where the arm stands, so that the gripper faces the cube along the arm (no wrist twist)."""
    tilt = axis_angle([0, 1, 0], -60)  # the right gripper (fingers along -x at rest) tilted 60 deg down
    to_cube = cube[:2] - base[:2]
    yaw = math.degrees(math.atan2(to_cube[1], to_cube[0])) - 180.0  # the arm's azimuth, 0 along -x
    pick = quaternion_multiply(axis_angle([0, 0, 1], yaw), tilt)
    above, at_cube = cube + offset(0, 0, 0.08), cube + offset(0, 0, -0.015)
    meet = MEETING_POINT
    return [
        Waypoint(0, *start, CLOSED),
        Waypoint(90, above, pick, OPEN),
        Waypoint(130, at_cube, pick, OPEN),
        Waypoint(170, at_cube, pick, CLOSED),
        Waypoint(200, meet + offset(0.05, 0, 0), tilt, CLOSED),
        Waypoint(HANDOVER_STEP, meet, tilt, CLOSED),
        Waypoint(290, meet, tilt, CLOSED),  # holds on until the left gripper has closed
        Waypoint(320, meet, tilt, OPEN),
        Waypoint(360, meet + offset(0.1, 0, 0), tilt, OPEN),
    ]


def standby_waypoints(start: tuple[np.ndarray, np.ndarray]) -> list[Waypoint]:
    """The left arm's waypoints until the handover: open, rolled 90 deg (fingers closing vertically, across the
    right gripper's), waiting clear of the meeting point."""
    receive = axis_angle([1, 0, 0], 90)
    return [
        Waypoint(0, *start, CLOSED),
        Waypoint(100, MEETING_POINT + offset(-0.12, 0, 0), receive, OPEN),
        Waypoint(HANDOVER_STEP, MEETING_POINT + offset(-0.12, 0, 0), receive, OPEN),
    ]


def receive_waypoints(standby: Waypoint, grasp: np.ndarray) -> list[Waypoint]:
    """The left arm's waypoints from the handover on: the mocap body moves to `grasp` (3,), closes, takes the cube
    once the right gripper has let go, and backs off with it."""
    return [
        standby,
        Waypoint(260, grasp, standby.orientation, OPEN),
        Waypoint(280, grasp, standby.orientation, CLOSED),
        Waypoint(330, grasp, standby.orientation, CLOSED),
        Waypoint(370, grasp + offset(-0.1, 0, 0.02), standby.orientation, CLOSED),
    ]


class MocapTransferCube:
    """The end-effector variant of the scene: gripper links welded to mocap bodies, fingers position-controlled."""

    def __init__(self):
        from dm_control import mujoco as dm_mujoco
        from gym_aloha.constants import ASSETS_DIR, DT

        xml = ASSETS_DIR / "bimanual_viperx_end_effector_transfer_cube.xml"
        self.physics = dm_mujoco.Physics.from_xml_path(str(xml))
        model = self.physics.model
        model.eq_solimp[:, :3] = WELD_SOLIMP
        self._welds = [  # (gripper body, weld relative pose: gripper pose in the mocap body's frame)
            (model.ptr.body(model.eq_obj2id[i]).name, model.eq_data[i, 3:6].copy(), model.eq_data[i, 6:10].copy())
            for i in range(model.neq)
        ]
        self._sub_steps = round(DT / model.opt.timestep)
        box = self.physics.model.ptr.joint("red_box_joint").qposadr[0]
        self._box = slice(box, box + 7)

    def rollout(self, cube_pose: np.ndarray, steps: int) -> np.ndarray:
        """(steps, 14) joint actions for the joint environment: the mocap rollout's arm joints after each step and
        its gripper commands, normalised."""
        from gym_aloha.constants import (
            PUPPET_GRIPPER_POSITION_CLOSE,
            START_ARM_POSE,
            normalize_puppet_gripper_position,
            unnormalize_puppet_gripper_position,
        )

        physics = self.physics
        physics.reset()
        with physics.reset_context():
            physics.data.qpos[:16] = START_ARM_POSE
            physics.data.qpos[self._box] = cube_pose
        left_start, right_start = self.mocap_poses()
        cube = np.asarray(cube_pose[:3], dtype=np.float64)
        right = pick_waypoints(cube, right_start, physics.named.data.xpos["vx300s_right"].copy())
        left = standby_waypoints(left_start)
        closed = PUPPET_GRIPPER_POSITION_CLOSE
        physics.data.ctrl[:] = [closed, -closed, closed, -closed]
        actions = np.zeros((steps, 14))
        for t in range(steps):
            if t == HANDOVER_STEP:  # the right gripper holds the cube up: aim the left fingers at where it is
                left = receive_waypoints(left[-1], self.grasp_target())
            grippers = []
            for arm, waypoints in enumerate((left, right)):
                position, orientation, gripper = interpolate(waypoints, t)
                physics.data.mocap_pos[arm] = position
                physics.data.mocap_quat[arm] = orientation
                finger = unnormalize_puppet_gripper_position(gripper)
                physics.data.ctrl[2 * arm : 2 * arm + 2] = [finger, -finger]
                grippers.append(normalize_puppet_gripper_position(finger))
            physics.step(self._sub_steps)
            qpos = physics.data.qpos
            actions[t] = np.concatenate([qpos[0:6], grippers[:1], qpos[8:14], grippers[1:]])
        return actions

    def grasp_target(self) -> np.ndarray:
        """Where the left mocap body must go for the midpoint of the left fingers to reach the cube's centre."""
        named = self.physics.named.data
        fingers = [named.geom_xpos[f"vx300s_left/10_{side}_gripper_finger"] for side in ("left", "right")]
        return self.physics.data.mocap_pos[0] + named.xpos["box"] - np.mean(fingers, axis=0)

    def mocap_poses(self) -> list[tuple[np.ndarray, np.ndarray]]:
        """Where the welds hold the mocap bodies for the grippers' current poses (left, then right)."""
        import mujoco

        poses = []
        for gripper, rel_pos, rel_quat in self._welds:
            inverse_pos, inverse_quat = np.zeros(3), np.zeros(4)
            mujoco.mju_negPose(inverse_pos, inverse_quat, rel_pos, rel_quat)
            pos, quat = np.zeros(3), np.zeros(4)
            named = self.physics.named.data
            mujoco.mju_mulPose(pos, quat, named.xpos[gripper], named.xquat[gripper], inverse_pos, inverse_quat)
            poses.append((pos, quat))
        return poses


class ScriptedTransferExpert:
    """The `Policy` interface: plans the whole episode at its first step, then returns the rest of the plan."""

    def __init__(self, env):
        from vkt_envs.aloha.env import AlohaTransferCube

        if not isinstance(env, AlohaTransferCube):
            raise TypeError(f"the ALOHA expert needs an AlohaTransferCube environment, got {type(env).__name__}")
        self.env = env
        self._mocap = MocapTransferCube()
        self._plan: np.ndarray | None = None

    def reset(self, instruction: str) -> None:
        self._plan = None

    def plan(self) -> np.ndarray:
        """(max_steps, 14) joint actions for the environment's current cube."""
        return self._mocap.rollout(self.env.cube_pose, max(self.env.max_steps, EPISODE_STEPS))

    def act(self, observation: Observation) -> np.ndarray:
        if self._plan is None or observation.step == 0:
            self._plan = self.plan()
        step = min(observation.step, len(self._plan) - 1)
        return self._plan[step:]
