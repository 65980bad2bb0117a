"""The tasks of the Calvin-protocol tabletop: names, families and language annotations.

27 tasks over Calvin's families: open/close the drawer, move the slider left/right, turn the LED and the light bulb
on/off, lift, push (left/right) and rotate (left/right) each block, stack and unstack blocks, place a held block in
the drawer, and push a block into the open drawer. "Left" is the robot's left (+y); rotating left is
counter-clockwise seen from above. Each task has three annotations; evaluation uses the first (Calvin evaluates
with one per task), play data draws among them. The oracle is in `oracle`, preconditions and effects in
`symbolic`.
"""

from __future__ import annotations

from dataclasses import dataclass

from vkt_envs.calvin import layout

COLORS = tuple(layout.BLOCKS)


@dataclass(frozen=True)
class Task:
    name: str
    family: str  # drawer, slider, led, bulb, lift, push, rotate, stack, unstack, place_in_drawer, push_into_drawer
    annotations: tuple[str, ...]
    block: str | None = None
    sign: int = 0  # +1: open / left / on; -1: close / right / off


_FIXTURES = (  # name, family, sign, annotations separated by "; "
    ("open_drawer", "drawer", 1, "open the drawer; pull the handle to open the drawer; pull the drawer out"),
    ("close_drawer", "drawer", -1, "close the drawer; push the drawer shut; push the handle to close the drawer"),
    (
        "move_slider_left",
        "slider",
        1,
        "move the sliding door to the left; push the slider to the left; slide the door left",
    ),
    (
        "move_slider_right",
        "slider",
        -1,
        "move the sliding door to the right; push the slider to the right; slide the door right",
    ),
    ("turn_on_led", "led", 1, "turn on the led; press the button to turn on the green light; switch the led on"),
    ("turn_off_led", "led", -1, "turn off the led; press the button to turn off the green light; switch the led off"),
    (
        "turn_on_lightbulb",
        "bulb",
        1,
        "turn on the light bulb; push the lever forward to light the lamp; switch the yellow lamp on",
    ),
    (
        "turn_off_lightbulb",
        "bulb",
        -1,
        "turn off the light bulb; pull the lever back to turn the lamp off; switch the yellow lamp off",
    ),
    (
        "stack_block",
        "stack",
        0,
        "stack the block on another block; put the block you hold on top of another one; place the block onto a block",
    ),
    (
        "unstack_block",
        "unstack",
        0,
        "take the top block off the stack; unstack the blocks; remove the block from the tower",
    ),
    (
        "place_in_drawer",
        "place_in_drawer",
        0,
        "place the block in the drawer; put the held block into the drawer; drop the block into the drawer",
    ),
    (
        "push_into_drawer",
        "push_into_drawer",
        0,
        "push the block into the drawer; move a block from the table into the drawer; get a block into the open drawer",
    ),
)
_BLOCK_TASKS = (  # name and annotations with {c} for the colour, {side} left/right, {turn} the rotation sense
    (
        "lift_{c}_block_table",
        "lift",
        0,
        "lift the {c} block; pick up the {c} block from the table; grasp the {c} block and lift it",
    ),
    (
        "push_{c}_block_{side}",
        "push",
        0,
        "push the {c} block to the {side}; slide the {c} block {side}; nudge the {c} block towards the {side}",
    ),
    (
        "rotate_{c}_block_{side}",
        "rotate",
        0,
        "rotate the {c} block to the {side}; turn the {c} block {turn}; twist the {c} block {side}wards",
    ),
)


def _tasks() -> dict[str, Task]:
    tasks = [Task(name, family, tuple(text.split("; ")), sign=sign) for name, family, sign, text in _FIXTURES]
    for c in COLORS:
        for name, family, _, text in _BLOCK_TASKS:
            sides = (
                (("left", 1, "counter-clockwise"), ("right", -1, "clockwise")) if "{side}" in name else (("", 0, ""),)
            )
            for side, sign, turn in sides:
                words = {"c": c, "side": side, "turn": turn}
                annotations = tuple(a.format(**words) for a in text.split("; "))
                tasks.append(Task(name.format(**words), family, annotations, c, sign))
    return {task.name: task for task in tasks}


TASKS: dict[str, Task] = _tasks()
TASK_NAMES: tuple[str, ...] = tuple(TASKS)
