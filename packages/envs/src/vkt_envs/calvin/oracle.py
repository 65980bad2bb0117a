"""Calvin's task oracle for the tabletop: did a task happen between the state at the start of a subtask and now?

Like Calvin's, the oracle fires only for the task asked (doing something else is not a failure, just not a success)
and compares two `SceneState` snapshots, nothing in between.
"""

from __future__ import annotations

import numpy as np

from vkt_envs.calvin import layout
from vkt_envs.calvin.scene import SceneState
from vkt_envs.calvin.tasks import Task

LIFT_HEIGHT = 0.05  # a lifted block is this much higher than it started
MOVED = 0.05  # a pushed block moved this far along y
ROTATED = np.radians(45)  # a rotated block turned this far about z


def _yaw_change(start: np.ndarray, now: np.ndarray) -> float:
    """Signed rotation about world z from quaternion `start` to `now` (x, y, z, w), in (-pi, pi]."""

    def matrix(q):
        x, y, z, w = q
        return np.array(
            [
                [1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
                [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
                [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)],
            ]
        )

    relative = matrix(now) @ matrix(start).T
    return float(np.arctan2(relative[1, 0], relative[0, 0]))


def _upright(orientation: np.ndarray) -> bool:
    x, y, _, _ = orientation
    return 1 - 2 * (x * x + y * y) > 0.9  # the block's z axis within about 25 degrees of up


def succeeded(task: Task, start: SceneState, now: SceneState) -> bool:
    """Did `task` happen between `start` and `now`?"""
    f = task.family
    if f == "drawer":
        moved = (now.drawer - start.drawer) * task.sign
        return moved > 0.08 and (now.drawer > layout.DRAWER_IS_OPEN if task.sign > 0 else now.drawer < 0.04)
    if f == "slider":
        return (now.slider - start.slider) * task.sign > 0.15
    if f == "led":
        return start.led != (task.sign > 0) and now.led == (task.sign > 0)
    if f == "bulb":
        return start.bulb != (task.sign > 0) and now.bulb == (task.sign > 0)
    if f in ("lift", "push", "rotate"):
        a, b = start.blocks[task.block], now.blocks[task.block]
        if not (a.on_table and a.on is None):
            return False
        if f == "lift":
            return b.grasped and b.position[2] > a.position[2] + LIFT_HEIGHT
        if not (b.on_table and not b.grasped and _upright(b.orientation)):
            return False
        if f == "push":
            return (b.position[1] - a.position[1]) * task.sign > MOVED
        return _yaw_change(a.orientation, b.orientation) * task.sign > ROTATED
    if f == "stack":
        return any(
            b.on is not None and b.on != start.blocks[c].on and not b.grasped and _upright(b.orientation)
            for c, b in now.blocks.items()
        )
    if f == "unstack":
        return any(
            start.blocks[c].on is not None and b.on is None and b.on_table and not b.grasped
            for c, b in now.blocks.items()
        )
    if f == "place_in_drawer":
        return any(
            start.blocks[c].grasped and not start.blocks[c].in_drawer and b.in_drawer and not b.grasped
            for c, b in now.blocks.items()
        )
    if f == "push_into_drawer":
        return any(start.blocks[c].on_table and b.in_drawer and not b.grasped for c, b in now.blocks.items())
    raise ValueError(f"calvin: task {task.name!r} has an unknown family {f!r}")
