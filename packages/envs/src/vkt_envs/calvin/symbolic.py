"""The symbolic state of the tabletop, which Calvin-style chains are planned over: where each block is, which way
each fixture stands; each task's preconditions (`infeasible`) and effects (`effect`), and the start a single-task
reset needs (`feasible_start`).
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np

from vkt_envs.calvin import layout
from vkt_envs.calvin.scene import SceneState
from vkt_envs.calvin.tasks import COLORS, Task

PUSH_DISTANCE = 0.10  # how far the expert pushes a block, and what the sampler assumes
PUSH_Y_LIMITS = (-0.32, 0.22)  # pushed blocks stay clear of the button, the switch and the desk's edge
PUSH_CLEARANCE = 0.10  # other blocks this close to a push's path (in x) or its ends (in y) block it


@dataclass(frozen=True)
class Symbolic:
    drawer_open: bool
    slider_left: bool
    led: bool
    bulb: bool
    where: dict[str, str]  # colour -> "table", "drawer", "held", "on <colour>" or "lost"
    xy: dict[str, tuple[float, float]]  # last known desk position of each block

    @property
    def holding(self) -> str | None:
        return next((c for c, w in self.where.items() if w == "held"), None)

    def free(self, color: str) -> bool:
        """On the desk top with nothing on it."""
        return self.where[color] == "table" and f"on {color}" not in self.where.values()


def from_initial(start: layout.InitialState) -> Symbolic:
    return Symbolic(
        start.drawer > layout.DRAWER_IS_OPEN,
        start.slider > layout.SLIDER_IS_LEFT,
        start.led,
        start.switch > 0,
        dict.fromkeys(start.blocks, "table"),
        {c: (x, y) for c, (x, y, _) in start.blocks.items()},
    )


def from_scene(state: SceneState) -> Symbolic:
    where = {}
    for c, b in state.blocks.items():
        if b.grasped and not b.on_table and b.on is None and not b.in_drawer:
            where[c] = "held"
        elif b.in_drawer:
            where[c] = "drawer"
        elif b.on is not None:
            where[c] = f"on {b.on}"
        else:
            where[c] = "table" if b.on_table else "lost"
    return Symbolic(
        state.drawer > layout.DRAWER_IS_OPEN,
        state.slider > layout.SLIDER_IS_LEFT,
        state.led,
        state.bulb,
        where,
        {c: (float(b.position[0]), float(b.position[1])) for c, b in state.blocks.items()},
    )


def stack_target(state: Symbolic, held: str) -> str | None:
    """The block a held block is stacked on: the first free one, in colour order."""
    return next((c for c in COLORS if c != held and state.free(c)), None)


def free_spot(xy: dict[str, tuple[float, float]], where: dict[str, str], moving: str) -> tuple[float, float]:
    """A desk place for an unstacked block: the first of a fixed grid at least 12 cm from every block on the
    desk, else the grid point farthest from them."""
    others = [xy[c] for c, w in where.items() if c != moving and w == "table"]
    best, best_distance = None, -1.0
    for x in np.linspace(*layout.BLOCK_AREA_X, 3):
        for y in np.linspace(*layout.BLOCK_AREA_Y, 9):
            distance = min((np.hypot(x - ox, y - oy) for ox, oy in others), default=np.inf)
            if distance >= 0.12:
                return float(x), float(y)
            if distance > best_distance:
                best, best_distance = (float(x), float(y)), distance
    return best


def infeasible(task: Task, state: Symbolic) -> str | None:
    """Why `task` cannot be done from `state`, or None when it can."""
    f, held = task.family, state.holding
    if f in ("stack", "place_in_drawer"):
        if held is None:
            return "the hand holds no block"
        if f == "stack" and stack_target(state, held) is None:
            return "no free block to stack on"
        if f == "place_in_drawer" and not state.drawer_open:
            return "the drawer is closed"
        return None
    if held is not None:
        return f"the hand holds the {held} block"
    if f == "drawer":
        return (
            None
            if state.drawer_open != (task.sign > 0)
            else f"the drawer is already {'open' if state.drawer_open else 'closed'}"
        )
    if f == "slider":
        return (
            None
            if state.slider_left != (task.sign > 0)
            else f"the slider is already {'left' if state.slider_left else 'right'}"
        )
    if f in ("led", "bulb"):
        on = state.led if f == "led" else state.bulb
        return (
            None
            if on != (task.sign > 0)
            else f"the {'led' if f == 'led' else 'light bulb'} is already {'on' if on else 'off'}"
        )
    if f == "unstack":
        return None if any(w.startswith("on ") for w in state.where.values()) else "no block is stacked"
    if f == "push_into_drawer":
        if not state.drawer_open:
            return "the drawer is closed"
        return None if any(state.free(c) for c in COLORS) else "no free block on the desk"
    if not state.free(task.block):
        return f"the {task.block} block is not free on the desk (it is {state.where[task.block]})"
    if f == "push":
        return _push_blocked(state, task.block, task.sign)
    return None


def _push_blocked(state: Symbolic, color: str, sign: int) -> str | None:
    x, y = state.xy[color]
    end = y + sign * PUSH_DISTANCE
    if not PUSH_Y_LIMITS[0] <= end <= PUSH_Y_LIMITS[1]:
        return f"the {color} block would leave the desk area (y = {end:.2f})"
    lo, hi = min(y, end) - PUSH_CLEARANCE, max(y, end) + PUSH_CLEARANCE
    for other, w in state.where.items():
        ox, oy = state.xy[other]
        if (
            other != color
            and w in ("table", *(f"on {c}" for c in COLORS))
            and abs(ox - x) < PUSH_CLEARANCE
            and lo < oy < hi
        ):
            return f"the {other} block is in the way"
    return None


def feasible_start(start: layout.InitialState, task: Task, seed: int) -> tuple[layout.InitialState, tuple[str, ...]]:
    """A start from which `task` is feasible: `start` itself when it is; else with the fixture it needs flipped,
    blocks re-drawn (deterministically from `seed`) until a push is clear, and the subtasks to run first
    (lift a block for stack and place_in_drawer; lift and stack for unstack)."""
    fixtures = {"drawer": ("drawer", layout.DRAWER_OPEN), "slider": ("slider", layout.SLIDER_TRAVEL)}
    f, positive = task.family, task.sign > 0
    if f in fixtures:
        field, value = fixtures[f]
        start = replace(start, **{field: 0.0 if positive else value})
    elif f == "led":
        start = replace(start, led=not positive)
    elif f == "bulb":
        start = replace(start, switch=-layout.SWITCH_RESET if positive else layout.SWITCH_RESET)
    elif f in ("place_in_drawer", "push_into_drawer"):
        start = replace(start, drawer=layout.DRAWER_OPEN)
    for attempt in range(1, 200):
        if f != "push" or infeasible(task, from_initial(start)) is None:
            break
        start = replace(start, blocks=layout.initial_state(seed + 7919 * attempt).blocks)
    setup = {"stack": ("lift_red_block_table",), "place_in_drawer": ("lift_red_block_table",)}
    setup["unstack"] = ("lift_red_block_table", "stack_block")
    return start, setup.get(f, ())


def effect(task: Task, state: Symbolic) -> Symbolic:
    """The state after `task` succeeds from `state` (which must satisfy its preconditions)."""
    f = task.family
    where, xy = dict(state.where), dict(state.xy)
    if f == "drawer":
        return replace(state, drawer_open=task.sign > 0)
    if f == "slider":
        return replace(state, slider_left=task.sign > 0)
    if f == "led":
        return replace(state, led=task.sign > 0)
    if f == "bulb":
        return replace(state, bulb=task.sign > 0)
    if f == "lift":
        where[task.block] = "held"
    elif f == "push":
        x, y = xy[task.block]
        xy[task.block] = (x, y + task.sign * PUSH_DISTANCE)
    elif f == "stack":
        held = state.holding
        target = stack_target(state, held)
        where[held], xy[held] = f"on {target}", xy[target]
    elif f == "unstack":
        top = next(c for c, w in where.items() if w.startswith("on "))
        where[top] = "table"
        xy[top] = free_spot(xy, where, top)
    elif f == "place_in_drawer":
        where[state.holding] = "drawer"
    elif f == "push_into_drawer":
        where[next(c for c in COLORS if state.free(c))] = "drawer"
    return replace(state, where=where, xy=xy)
