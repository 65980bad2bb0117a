"""The scripted experts' plans for every Calvin-protocol task, from any state where the task is feasible.

`plan` reads the scene's state when a subtask begins, plans a path of end-effector poses through
waypoints (hand pointing down; approach from above, slow near contact, retreat upwards) and replays it as
absolute 6-DoF pose + gripper actions, which the environment turns into joint targets by inverse kinematics.
Blocks pushed into the drawer are carried there (lifted over the desk's edge and dropped in); the oracle only
asks that they end up inside. Measured: 540/540 (27 tasks x seeds 100-119), average chain length 5.00 over the
first 100 chains of seed 0. The expert policy (`expert.CalvinExpert`) replays a plan; the environment plays one
to set up a start where its task is feasible (a block lifted first), so the plans read the scene, not the Env.
"""

from __future__ import annotations

import numpy as np

from vkt_envs.calvin import layout
from vkt_envs.calvin.scene import CalvinScene, SceneState
from vkt_envs.calvin.symbolic import PUSH_DISTANCE, free_spot, from_scene, stack_target
from vkt_envs.calvin.tasks import COLORS, Task

SAFE_Z = 0.20  # hand height for moves between places
FAST, SLOW = 0.012, 0.005  # metres per step in free space / near contact
TURN = 0.06  # radians of hand yaw per step
FINGER_HALF_X = 0.015  # closed fingers, along the hand's x
FINGER_HALF_Y = 0.03  # closed fingers, along the hand's y (the closing direction)
TIP_BELOW_TCP = 0.011
SLOT_X = (layout.DRAWER_HANDLE_X + 0.0075 + layout.DRAWER_FRONT_X) / 2  # between handle bar and drawer front
SLOT_Y = sum(layout.DRAWER_HANDLE_Y) / 2
ROTATION = np.radians(85)


class Path:
    """Waypoints -> one action per step: linear in position and yaw, at most `speed` metres a step."""

    def __init__(self, start: np.ndarray, yaw: float, gripper_open: bool):
        self.position, self.yaw, self.open = np.asarray(start, dtype=np.float64), float(yaw), gripper_open
        self.actions: list[np.ndarray] = []

    def _row(self) -> np.ndarray:
        return np.array([*self.position, np.pi, 0.0, self.yaw, 1.0 if self.open else -1.0])

    def to(self, x=None, y=None, z=None, yaw=None, speed=FAST) -> Path:
        target = np.array([v if v is not None else p for v, p in zip((x, y, z), self.position, strict=True)])
        yaw = self.yaw if yaw is None else float(yaw)
        steps = max(1, int(np.ceil(max(np.linalg.norm(target - self.position) / speed, abs(yaw - self.yaw) / TURN))))
        start, start_yaw = self.position, self.yaw
        for k in range(1, steps + 1):
            self.position = start + (target - start) * k / steps
            self.yaw = start_yaw + (yaw - start_yaw) * k / steps
            self.actions.append(self._row())
        return self

    def grip(self, gripper_open: bool, steps: int = 10) -> Path:
        self.open = gripper_open
        self.actions.extend(self._row() for _ in range(steps))
        return self

    def wait(self, steps: int) -> Path:
        self.actions.extend(self._row() for _ in range(steps))
        return self


def grasp_yaw(orientation: np.ndarray, symmetry: float, turn: float = 0.0) -> float:
    """The hand yaw that closes the fingers across a graspable pair of faces, nearest to -turn / 2 (so that a
    rotation by `turn` afterwards stays well inside the wrist's range)."""
    x, y, z, w = orientation
    block_yaw = np.arctan2(2 * (w * z + x * y), 1 - 2 * (y * y + z * z))
    centre = -turn / 2
    return float(block_yaw + symmetry * np.round((centre - block_yaw) / symmetry))


def half_extent_y(size: tuple[float, float, float], orientation: np.ndarray) -> float:
    """Half the extent along world y of a box with full `size` rotated about z."""
    x, y, z, w = orientation
    yaw = np.arctan2(2 * (w * z + x * y), 1 - 2 * (y * y + z * z))
    return 0.5 * (abs(size[0] * np.sin(yaw)) + abs(size[1] * np.cos(yaw)))


def plan(task: Task, scene: CalvinScene) -> list[np.ndarray]:
    """Every action of the expert for `task` from the scene's current state."""
    state = scene.snapshot()
    tcp, orientation = scene.tcp_pose()
    yaw = float(
        np.arctan2(
            2 * (orientation[3] * orientation[2] + orientation[0] * orientation[1]),
            1 - 2 * (orientation[1] ** 2 + orientation[2] ** 2),
        )
    )
    holding = state.holding
    path = Path(tcp, yaw, gripper_open=holding is None and state.gripper > 0.03)
    path.to(z=max(tcp[2], SAFE_Z if holding is None else SAFE_Z + 0.03), speed=SLOW if tcp[2] < 0.05 else FAST)
    f = task.family
    if f == "drawer":
        slot = SLOT_X - state.drawer
        target = SLOT_X - layout.DRAWER_OPEN - 0.015 if task.sign > 0 else SLOT_X + 0.01
        path.grip(False, 4).to(slot, SLOT_Y, 0.10, 0.0).to(z=layout.DRAWER_HANDLE_Z, speed=SLOW)
        path.to(x=target, speed=SLOW).to(z=0.10, speed=SLOW)
    elif f == "slider":
        handle = layout.DOOR_Y0 + state.slider
        side = handle - task.sign * (0.0075 + FINGER_HALF_Y + 0.012)
        end = layout.DOOR_Y0 + (layout.SLIDER_TRAVEL + 0.005 if task.sign > 0 else -0.005)
        path.grip(False, 4).to(layout.DOOR_HANDLE_X, side, 0.24, 0.0).to(z=0.13, speed=SLOW)
        path.to(y=end - task.sign * (0.0075 + FINGER_HALF_Y), speed=SLOW).to(x=layout.DOOR_HANDLE_X - 0.05, speed=SLOW)
    elif f == "led":
        x, y = layout.BUTTON_XY
        press = layout.BUTTON_TOP_Z - 0.013 + TIP_BELOW_TCP
        path.grip(False, 4).to(x, y, 0.12, 0.0).to(z=press + 0.02, speed=SLOW).to(z=press, speed=0.003).wait(3)
        path.to(z=0.12, speed=SLOW)
    elif f == "bulb":
        x, y = layout.SWITCH_XY
        top = layout.SWITCH_LENGTH * np.sin(layout.SWITCH_RESET) + 0.014  # the knob's far side
        start = x - task.sign * (top + FINGER_HALF_X + 0.012)
        end = x + task.sign * (0.09 * np.sin(layout.SWITCH_RESET) + FINGER_HALF_X)
        path.grip(False, 4).to(start, y, 0.16, 0.0).to(z=0.11, speed=SLOW).to(x=end, speed=SLOW)
        path.to(x=end - task.sign * 0.02, speed=SLOW).to(z=0.18, speed=SLOW)
    elif f in ("lift", "rotate", "unstack", "push_into_drawer"):
        color = task.block
        if f == "unstack":
            color = next(c for c, b in state.blocks.items() if b.on is not None)
        if f == "push_into_drawer":
            color = next(c for c in COLORS if from_scene(state).free(c))
        block = state.blocks[color]
        shape = layout.BLOCKS[color]
        turn = task.sign * ROTATION if f == "rotate" else 0.0
        g = grasp_yaw(block.orientation, shape.grasp_symmetry, turn)
        x, y, z = block.position
        grasp_z = max(z, 0.018 + z - shape.size[2] / 2)
        path.grip(True, 2).to(x, y, SAFE_Z, g).to(z=grasp_z + 0.04).to(z=grasp_z, speed=SLOW).grip(False, 12)
        if f == "lift":
            path.to(z=grasp_z + 0.13, speed=SLOW)
        elif f == "rotate":
            path.to(z=grasp_z + 0.015, speed=SLOW).to(yaw=g + turn).to(z=grasp_z + 0.003, speed=SLOW)
            path.grip(True, 8).to(z=SAFE_Z, speed=SLOW)
        else:
            path.to(z=SAFE_Z, speed=SLOW)
            if f == "unstack":
                symbolic = from_scene(state)
                fx, fy = free_spot(symbolic.xy, {**symbolic.where, color: "held"}, color)
                path.to(fx, fy).to(z=shape.size[2] / 2 + 0.04).to(z=shape.size[2] / 2 + 0.006, speed=SLOW)
            else:
                _over_drawer(path, state)
            path.grip(True, 8).to(z=SAFE_Z, speed=SLOW)
    elif f == "push":
        block = state.blocks[task.block]
        x, y, _ = block.position
        reach = half_extent_y(layout.BLOCKS[task.block].size, block.orientation) + FINGER_HALF_X
        path.grip(False, 4).to(x, y - task.sign * (reach + 0.02), SAFE_Z, np.pi / 2).to(z=0.03, speed=SLOW)
        path.to(y=y + task.sign * (PUSH_DISTANCE - reach), speed=SLOW).to(
            y=y + task.sign * (PUSH_DISTANCE - reach - 0.02), speed=SLOW
        )
        path.to(z=SAFE_Z, speed=SLOW)
    elif f == "stack":
        target = stack_target(from_scene(state), holding)
        below = state.blocks[target]
        height = below.position[2] + layout.BLOCKS[target].size[2] / 2 + layout.BLOCKS[holding].size[2] / 2
        path.to(*below.position[:2]).to(z=height + 0.04).to(z=height + 0.008, speed=SLOW).grip(True, 8)
        path.to(z=SAFE_Z, speed=SLOW)
    elif f == "place_in_drawer":
        _over_drawer(path, state)
        path.grip(True, 8).to(z=SAFE_Z, speed=SLOW)
    else:
        raise ValueError(f"calvin: no expert for task family {f!r}")
    return path.actions


def _over_drawer(path: Path, state: SceneState) -> None:
    """Carry the held block over the open drawer's exposed part, above the one of three places along it that is
    farthest from the blocks already inside, and lower it below the desk top."""
    (x0, _), (y0, y1), _ = layout.drawer_interior(state.drawer)
    inside = [b.position[1] for b in state.blocks.values() if b.in_drawer]
    places = np.linspace(y0 + 0.05, y1 - 0.05, 3)
    y = max(places, key=lambda p: min((abs(p - o) for o in inside), default=1.0))
    path.to((x0 + layout.TABLE_X[0]) / 2, y).to(z=0.0, speed=SLOW)
