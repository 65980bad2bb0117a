"""Forward kinematics held against a simulator: the largest distance between our frames and the simulator's own."""

from __future__ import annotations

import numpy as np
import torch

from vkt_chain import RobotModel, RobotSpec
from vkt_chain.scenes import open_scene


def frame_errors(robot: RobotModel, reference: RobotSpec, configurations: int = 5) -> float:
    """Largest distance (m) between `robot`'s frames and those of the simulator that loads `reference`'s model
    (with the same joints), over `configurations` random joint configurations within the limits."""
    scene = open_scene(reference)
    try:
        assert scene.robot.joint_names == robot.joint_names
        assert len(scene.simulator_frames) >= len(robot.joint_names)  # every moving link is compared
        low, high = robot.joint_limits.T
        qs = np.random.default_rng(0).uniform(low, high, size=(configurations, len(robot.joint_names)))
        ours = robot.frame_positions(torch.from_numpy(qs), scene.simulator_frames).numpy()
        errors = []
        for q, expected in zip(qs, ours, strict=True):
            scene.set_joint_positions(q)
            simulated = np.stack([scene.frame_position(f) for f in scene.simulator_frames])
            errors.append(np.abs(expected - simulated).max())
        return max(errors)
    finally:
        scene.close()
