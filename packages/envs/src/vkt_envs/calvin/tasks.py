"""The tasks of the Calvin-protocol tabletop: names, families and language annotations.

27 tasks over Calvin's families: open/close the drawer, move the slider left/right, turn the LED and the light bulb
on/off, lift, push (left/right) and rotate (left/right) each block, stack and unstack blocks, place a held block in
the drawer, and push a block into the open drawer. "Left" is the robot's left (+y); rotating left is
counter-clockwise seen from above. Each task has three training annotations, which play data draws among, and
a held-out phrasing that only evaluation uses: as in Calvin, whose evaluation phrasings
(`new_playtable_validation.yaml`) differ from its training annotations, an evaluated policy never hears its
instruction worded as in training. Each held-out phrasing shares words with its own task's training annotations
and is closer to them (Jaccard over words) than to any other task's, so a policy that maps an unseen phrasing to
the nearest known one (the image-free baseline) finds its task. The oracle is in `oracle`, preconditions and
effects in `symbolic`.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from vkt_envs.calvin import layout

COLORS = tuple(layout.BLOCKS)


@dataclass(frozen=True)
class Task:
    name: str
    family: str  # drawer, slider, led, bulb, lift, push, rotate, stack, unstack, place_in_drawer, push_into_drawer
    annotations: tuple[str, ...]  # training phrasings: play data draws among them
    held_out: tuple[str, ...]  # evaluation phrasings, never in training (Calvin's validation annotations)
    block: str | None = None
    sign: int = 0  # +1: open / left / on; -1: close / right / off

    def __post_init__(self) -> None:
        if not self.annotations or not self.held_out:
            raise ValueError(f"calvin: task {self.name} needs training annotations and held-out phrasings")
        shared = sorted(set(self.annotations) & set(self.held_out))
        if shared:
            raise ValueError(f"calvin: task {self.name}: held-out phrasings {shared} are also training annotations")

    @property
    def phrasings(self) -> tuple[str, ...]:
        """Every phrasing of the task: its training annotations, then its held-out ones."""
        return self.annotations + self.held_out


_FIXTURES = (  # name, family, sign, training annotations separated by "; ", held-out phrasing
    (
        "open_drawer",
        "drawer",
        1,
        "open the drawer; pull the handle to open the drawer; pull the drawer out",
        "grip the handle and open the drawer",
    ),
    (
        "close_drawer",
        "drawer",
        -1,
        "close the drawer; push the drawer shut; push the handle to close the drawer",
        "grip the handle and close the drawer",
    ),
    (
        "move_slider_left",
        "slider",
        1,
        "move the sliding door to the left; push the slider to the left; slide the door left",
        "push the sliding door to the left side",
    ),
    (
        "move_slider_right",
        "slider",
        -1,
        "move the sliding door to the right; push the slider to the right; slide the door right",
        "push the sliding door to the right side",
    ),
    (
        "turn_on_led",
        "led",
        1,
        "turn on the led; press the button to turn on the green light; switch the led on",
        "toggle the button to turn on the green light",
    ),
    (
        "turn_off_led",
        "led",
        -1,
        "turn off the led; press the button to turn off the green light; switch the led off",
        "toggle the button to turn off the green light",
    ),
    (
        "turn_on_lightbulb",
        "bulb",
        1,
        "turn on the light bulb; push the lever forward to light the lamp; switch the yellow lamp on",
        "use the switch to turn on the light bulb",
    ),
    (
        "turn_off_lightbulb",
        "bulb",
        -1,
        "turn off the light bulb; pull the lever back to turn the lamp off; switch the yellow lamp off",
        "use the switch to turn off the light bulb",
    ),
    (
        "stack_block",
        "stack",
        0,
        "stack the block on another block; put the block you hold on top of another one; place the block onto a block",
        "set the grasped block on top of another block",
    ),
    (
        "unstack_block",
        "unstack",
        0,
        "take the top block off the stack; unstack the blocks; remove the block from the tower",
        "take off the stacked block",
    ),
    (
        "place_in_drawer",
        "place_in_drawer",
        0,
        "place the block in the drawer; put the held block into the drawer; drop the block into the drawer",
        "store the grasped block in the drawer",
    ),
    (
        "push_into_drawer",
        "push_into_drawer",
        0,
        "push the block into the drawer; move a block from the table into the drawer; get a block into the open drawer",
        "slide a block off the table into the drawer",
    ),
)
_BLOCK_TASKS = (  # name, annotations and held-out phrasing with {c} the colour, {side} left/right, {turn} the sense
    (
        "lift_{c}_block_table",
        "lift",
        0,
        "lift the {c} block; pick up the {c} block from the table; grasp the {c} block and lift it",
        "lift the {c} block up off the table",
    ),
    (
        "push_{c}_block_{side}",
        "push",
        0,
        "push the {c} block to the {side}; slide the {c} block {side}; nudge the {c} block towards the {side}",
        "go push the {c} block {side}",
    ),
    (
        "rotate_{c}_block_{side}",
        "rotate",
        0,
        "rotate the {c} block to the {side}; turn the {c} block {turn}; twist the {c} block {side}wards",
        "take the {c} block and rotate it to the {side}",
    ),
)


def _tasks() -> dict[str, Task]:
    tasks = [
        Task(name, family, tuple(text.split("; ")), tuple(held.split("; ")), sign=sign)
        for name, family, sign, text, held in _FIXTURES
    ]
    for c in COLORS:
        for name, family, _, text, held in _BLOCK_TASKS:
            sides = (
                (("left", 1, "counter-clockwise"), ("right", -1, "clockwise")) if "{side}" in name else (("", 0, ""),)
            )
            for side, sign, turn in sides:
                words = {"c": c, "side": side, "turn": turn}
                annotations = tuple(a.format(**words) for a in text.split("; "))
                held_out = tuple(a.format(**words) for a in held.split("; "))
                tasks.append(Task(name.format(**words), family, annotations, held_out, c, sign))
    return {task.name: task for task in tasks}


TASKS: dict[str, Task] = _tasks()
TASK_NAMES: tuple[str, ...] = tuple(TASKS)


def training_instruction(task: str, rng: np.random.Generator) -> str:
    """One of `task`'s training annotations, drawn with `rng`: what play data is labelled with."""
    annotations = TASKS[task].annotations
    return annotations[rng.integers(len(annotations))]


def evaluation_instruction(task: str, seed: int = 0) -> str:
    """`task`'s held-out phrasing for an evaluation from scene seed `seed` (seed-chosen when it has several)."""
    held_out = TASKS[task].held_out
    return held_out[seed % len(held_out)]
