"""Inverse kinematics of a PyBullet arm, shared by the PyBullet environments (Calvin's Panda, the Kuka iiwa)."""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np


def solve_arm_ik(
    pb,
    client: int,
    robot: int,
    tcp_link: int,
    arm_joints: Sequence[int],
    position: Sequence[float],
    orientation: Sequence[float],
    lower: Sequence[float],
    upper: Sequence[float],
    rest: Sequence[float],
    max_iterations: int,
    iterations: int = 1,
) -> np.ndarray:
    """Arm joint positions that put `tcp_link` at the pose, from the current joints. With `iterations` > 1 the
    solve repeats from its last solution (it converges for far targets); the joints are restored after."""
    kw = {"physicsClientId": client}
    ranges = [hi - lo for lo, hi in zip(lower, upper, strict=True)]
    saved = [pb.getJointState(robot, j, **kw)[0] for j in arm_joints]
    q = np.array(saved)
    for _ in range(iterations):
        solution = pb.calculateInverseKinematics(
            robot, tcp_link, list(position), orientation, list(lower), list(upper), ranges, list(rest),
            maxNumIterations=max_iterations, residualThreshold=1e-5, **kw,
        )  # fmt: skip
        q = np.array(solution[: len(arm_joints)])
        if iterations > 1:
            for joint, value in zip(arm_joints, q, strict=True):
                pb.resetJointState(robot, joint, value, **kw)
    if iterations > 1:
        for joint, value in zip(arm_joints, saved, strict=True):
            pb.resetJointState(robot, joint, value, **kw)
    return q
