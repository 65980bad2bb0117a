"""CALVIN's evaluation sequences, reproduced: the symbolic initial conditions, each task's preconditions and effects,
and the generator that draws 1000 chains of five subtasks, the same ones (in the same order) as CALVIN's own
`get_sequences(1000)` (calvin_models/calvin_agent/evaluation/multistep_sequences.py); `make test-calvin` checks it
against CALVIN's code.

The generator, as CALVIN's: the initial conditions are every assignment of the symbolic state (LED, bulb, slider,
drawer, where each block is; nothing grasped) with one or two blocks on the table and at most one in each slider
half; the sequences are split evenly over them; for condition i, numpy's legacy generator seeded with i draws five
distinct task names at a time until a draw is feasible (every task matches exactly one of its rules from the state
the previous ones leave, no two tasks of one category), and the pairs are finally shuffled by the generator seeded
with 0. `initial_scene` turns a condition into calvin_env's `scene_obs` as CALVIN's evaluation does (block places
shuffled and rotated by a generator seeded with the FNV-1 hash of the condition).
"""

from __future__ import annotations

import functools
from collections.abc import Mapping
from dataclasses import dataclass
from itertools import permutations, product

import numpy as np

SEQUENCE_LENGTH = 5  # CALVIN's
SEQUENCES = 1000  # CALVIN's evaluation
BLOCKS = ("red", "blue", "pink")
SIDES = ("right", "left")

State = Mapping[str, object]


@dataclass(frozen=True)
class Rule:
    condition: dict[str, tuple]  # key -> the values it may have
    effect: dict[str, object]


def _rule(condition: dict, effect: dict) -> Rule:
    return Rule({k: v if isinstance(v, tuple) else (v,) for k, v in condition.items()}, effect)


def _tasks() -> dict[str, tuple[int, tuple[Rule, ...]]]:
    """Task name -> (category, rules), in CALVIN's order (that of calvin_env's conf/tasks/new_playtable_tasks.yaml,
    which the generator's draws index)."""
    tasks: dict[str, tuple[int, tuple[Rule, ...]]] = {}
    for verb in ("rotate", "push"):
        for colour, side in product(BLOCKS, SIDES):
            block = f"{colour}_block"
            tasks[f"{verb}_{block}_{side}"] = (1, (_rule({block: "table", "grasped": 0}, {block: "table"}),))
    for side, other in (("left", "right"), ("right", "left")):
        tasks[f"move_slider_{side}"] = (2, (_rule({"slider": other, "grasped": 0}, {"slider": side}),))
    tasks["open_drawer"] = (3, (_rule({"drawer": "closed", "grasped": 0}, {"drawer": "open"}),))
    tasks["close_drawer"] = (3, (_rule({"drawer": "open", "grasped": 0}, {"drawer": "closed"}),))
    for colour in BLOCKS:
        block, lifted = f"{colour}_block", {f"{colour}_block": "grasped", "grasped": 1}
        tasks[f"lift_{block}_table"] = (4, (_rule({block: "table", "grasped": 0}, lifted),))
        tasks[f"lift_{block}_slider"] = (
            5,
            tuple(
                _rule({block: f"slider_{half}", "slider": slider, "grasped": 0}, lifted)
                for half, slider in (("left", "right"), ("right", "left"))
            ),
        )
        tasks[f"lift_{block}_drawer"] = (6, (_rule({block: "drawer", "drawer": "open", "grasped": 0}, lifted),))
    tasks["place_in_slider"] = (
        7,
        tuple(
            _rule({f"{c}_block": "grasped", "slider": s, "grasped": 1}, {f"{c}_block": f"slider_{s}", "grasped": 0})
            for c, s in product(BLOCKS, SIDES)
        ),
    )
    tasks["place_in_drawer"] = (
        7,
        tuple(
            _rule({f"{c}_block": "grasped", "drawer": "open", "grasped": 1}, {f"{c}_block": "drawer", "grasped": 0})
            for c in BLOCKS
        ),
    )
    pairs = list(permutations(BLOCKS, 2))  # (top, bottom): red-blue, red-pink, blue-red, ...
    tasks["stack_block"] = (
        10,
        tuple(
            _rule(
                {f"{top}_block": "grasped", f"{bottom}_block": "table", "grasped": 1},
                {f"{top}_block": "stacked_top", f"{bottom}_block": "stacked_bottom", "grasped": 0},
            )
            for top, bottom in pairs
        ),
    )
    tasks["unstack_block"] = (
        11,
        tuple(
            _rule(
                {f"{top}_block": "stacked_top", f"{bottom}_block": "stacked_bottom", "grasped": 0},
                {f"{top}_block": "table", f"{bottom}_block": "table"},
            )
            for top, bottom in pairs
        ),
    )
    for light in ("lightbulb", "led"):
        tasks[f"turn_on_{light}"] = (8, (_rule({light: 0, "grasped": 0}, {light: 1}),))
        tasks[f"turn_off_{light}"] = (8, (_rule({light: 1, "grasped": 0}, {light: 0}),))
    sliders = ("slider_right", "slider_left")
    tasks["push_into_drawer"] = (
        9,
        tuple(
            _rule(
                {
                    f"{c}_block": "table",
                    **{f"{o}_block": sliders for o in BLOCKS if o != c},
                    "drawer": "open",
                    "grasped": 0,
                },
                {f"{c}_block": "drawer", "grasped": 0},
            )
            for c in BLOCKS
        ),
    )
    return tasks


TASKS = _tasks()
TASK_NAMES = tuple(TASKS)

# the symbolic state's keys and values, in CALVIN's order (the product's order is the conditions' order)
CONDITION_VALUES: dict[str, tuple] = {
    "led": (0, 1),
    "lightbulb": (0, 1),
    "slider": ("right", "left"),
    "drawer": ("closed", "open"),
    **{f"{c}_block": ("table", "slider_right", "slider_left") for c in BLOCKS},
    "grasped": (0,),
}


def initial_conditions() -> list[dict]:
    """Every evaluation start: one or two blocks on the table, at most one in each half of the slider."""
    conditions = []
    for values in product(*CONDITION_VALUES.values()):
        if values.count("table") in (1, 2) and values.count("slider_right") < 2 and values.count("slider_left") < 2:
            conditions.append(dict(zip(CONDITION_VALUES, values, strict=True)))
    return conditions


def next_states(state: State, task: str) -> list[dict]:
    """The states `task` can lead to from `state`: one per rule whose condition holds."""
    out = []
    for rule in TASKS[task][1]:
        if all(state[k] in allowed for k, allowed in rule.condition.items()):
            out.append({**state, **rule.effect})
    return out


def feasible(state: State, sequence: tuple[str, ...]) -> bool:
    """CALVIN's test of a drawn sequence: each task has exactly one rule that holds, and no category repeats."""
    if len({TASKS[task][0] for task in sequence}) < len(sequence):
        return False
    for task in sequence:
        states = next_states(state, task)
        if len(states) != 1:
            return False
        state = states[0]
    return True


@functools.lru_cache(maxsize=4)
def evaluation_sequences(count: int = SEQUENCES) -> tuple[tuple[dict, tuple[str, ...]], ...]:
    """(initial condition, five task names) pairs: CALVIN's `get_sequences(count)`, in its order (1000: about two
    minutes on one shared core; cached)."""
    if count < 1:
        raise ValueError(f"calvin_d: the number of sequences must be at least 1, got {count}")
    conditions = initial_conditions()
    shares = [len(part) for part in np.array_split(np.arange(count), len(conditions))]
    categories = [TASKS[task][0] for task in TASK_NAMES]
    pairs = []
    for i, (condition, share) in enumerate(zip(conditions, shares, strict=True)):
        rng = np.random.RandomState(i)
        drawn = 0
        while drawn < share:
            # CALVIN's choice(names, 5, replace=False) is the first five of a permutation: the same stream
            picked = rng.permutation(len(TASK_NAMES))[:SEQUENCE_LENGTH].tolist()
            if len({categories[k] for k in picked}) < SEQUENCE_LENGTH:
                continue
            sequence = tuple(TASK_NAMES[k] for k in picked)
            if feasible(condition, sequence):
                pairs.append((condition, sequence))
                drawn += 1
    np.random.RandomState(0).shuffle(pairs)
    return tuple(pairs)


# --- from a condition to calvin_env's scene_obs, as CALVIN's evaluation places the scene ------------------------
BLOCK_SLIDER = {
    "slider_left": (-0.240851662, 0.0924044687, 0.460990009),
    "slider_right": (0.0703416330, 0.0924044687, 0.460990009),
}
BLOCK_TABLE = ((0.0500000896, -0.120000177, 0.459990009), (0.229995412, -0.119995140, 0.459990010))
BLOCK_YAW = (np.pi / 2 - np.pi / 8, np.pi / 2 + np.pi / 8)
SLIDER_LEFT, DRAWER_OPEN, SWITCH_ON = 0.28, 0.22, 0.088


def fnv1_32(text: str) -> int:
    """The 32-bit FNV-1 hash of `text`'s UTF-8 bytes (CALVIN seeds each condition's placement with it)."""
    value = 0x811C9DC5
    for byte in text.encode():
        value = ((value * 0x01000193) & 0xFFFFFFFF) ^ byte
    return value


def initial_scene(condition: State) -> np.ndarray:
    """calvin_env's scene_obs (24,) for `condition`: slider, drawer, switch, bulb and LED states, then each block's
    position and Euler angles; the table places are shuffled and the yaws drawn by a generator seeded with the
    condition's hash, so a condition always gives the same scene."""
    rng = np.random.RandomState(fnv1_32(str({k: condition[k] for k in CONDITION_VALUES}.values())))
    table = [np.array(p) for p in BLOCK_TABLE]
    rng.shuffle(table)
    scene = np.zeros(24)
    scene[0] = SLIDER_LEFT if condition["slider"] == "left" else 0.0
    scene[1] = DRAWER_OPEN if condition["drawer"] == "open" else 0.0
    scene[3] = SWITCH_ON if condition["lightbulb"] == 1 else 0.0
    scene[4], scene[5] = condition["lightbulb"], condition["led"]
    for k, colour in enumerate(BLOCKS):
        place = condition[f"{colour}_block"]
        if place in BLOCK_SLIDER:
            position = BLOCK_SLIDER[place]
        elif colour == "red" or (colour == "blue" and condition["red_block"] != "table"):
            position = table[0]
        else:
            position = table[1]
        scene[6 + 6 * k : 9 + 6 * k] = position
        scene[11 + 6 * k] = rng.uniform(*BLOCK_YAW)
    return scene
