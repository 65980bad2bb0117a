"""The 17 Meta-World v3 tasks that stand in for the paper's 17 RLBench tasks (Table A4), with their instructions.

No CoppeliaSim is reachable here, so each RLBench task gets the Meta-World task whose skill is nearest. In the
order of the paper's Table A4 columns (match: exact = the same task; close = the same skill on other objects;
partial = the same motion pattern, a different goal; weak = only a loosely related motion). "expert" is the
scripted policy's success through `MetaWorldSuite` (absolute-target actions, 300 steps) over seeds 0-19, and the
mean and largest episode length of its successes (`benchmarks/expert_success.py metaworld --episodes 20`):

| paper (RLBench) | Meta-World v3    | match   | what the stand-in asks                           | expert | steps    |
| --------------- | ---------------- | ------- | ------------------------------------------------ | ------ | -------- |
| Put In Drawer   | bin-picking      | partial | pick a block up, drop it into the other bin      | 20/20  | 124, 264 |
| Reach Drag      | stick-pull       | close   | grasp a stick and drag an object with it         | 15/20  | 125, 197 |
| Turn Tap        | faucet-open      | close   | turn a faucet handle                             | 20/20  | 61, 65   |
| Slide Blocks    | push             | close   | push a puck across the table to a target         | 20/20  | 61, 71   |
| Open Drawer     | drawer-open      | exact   | pull a drawer open                               | 20/20  | 90, 93   |
| Money In Safe   | shelf-place      | partial | pick a block up, put it on a shelf of a cabinet  | 20/20  | 92, 119  |
| Place Wine      | peg-insert-side  | partial | slide a grasped peg sideways into a rack's hole  | 19/20  | 111, 249 |
| Sweep To Pan    | sweep-into       | close   | sweep a puck into a hole                         | 19/20  | 52, 64   |
| Meat Off Grill  | pick-out-of-hole | partial | lift an object out of its fixture to a goal      | 20/20  | 115, 126 |
| Phone On Base   | assembly         | partial | grasp a ring and seat it onto a post             | 20/20  | 90, 98   |
| Lid Off Pan     | disassemble      | close   | lift a ring off its post                         | 19/20  | 124, 182 |
| Close Microwave | door-close       | close   | swing a hinged door shut                         | 20/20  | 62, 76   |
| Close Box       | box-close        | close   | put the lid on a box (RLBench: a hinged lid)     | 18/20  | 108, 134 |
| Ball In Hoop    | basketball       | exact   | pick a ball up and drop it through a hoop        | 20/20  | 94, 117  |
| Push Button     | button-press     | close   | press a button in from the front (RLBench: down) | 20/20  | 60, 63   |
| Lift Block      | pick-place       | close   | grasp a puck and lift it to a goal               | 20/20  | 52, 59   |
| Close Jar       | dial-turn        | weak    | a rotation about a vertical axis (no lid, no jar) | 20/20  | 72, 80   |

Mean expert success 97.1%; the failures are genuine (none succeeds by 500 steps). Every task randomises its object
and goal positions per seed (object positions vary more than object sizes, which the architecture notes prefer for
learnability at CPU scale). `button-press-topdown` (presses down, as RLBench does) and `stick-push` are the
alternatives for Push Button and Reach Drag.
"""

from __future__ import annotations

from dataclasses import dataclass


@dataclass(frozen=True)
class SuiteTask:
    name: str  # the Meta-World v3 task, without its "-v3" suffix
    rlbench: str  # the column of the paper's Table A4 it stands in for
    match: str  # exact, close, partial or weak
    instructions: tuple[str, ...]  # phrasings; an episode draws one from its seed


SUITE = (
    SuiteTask(
        "bin-picking",
        "put in drawer",
        "partial",
        (
            "put the block in the other bin",
            "pick up the block and drop it into the empty bin",
            "move the block from one bin to the other",
        ),
    ),
    SuiteTask(
        "stick-pull",
        "reach and drag",
        "close",
        (
            "grab the stick and drag the object with it",
            "use the stick to pull the object to the target",
            "pick up the stick and pull the object along",
        ),
    ),
    SuiteTask(
        "faucet-open",
        "turn tap",
        "close",
        (
            "turn the tap on",
            "open the faucet",
            "rotate the faucet handle to open it",
        ),
    ),
    SuiteTask(
        "push",
        "slide blocks",
        "close",
        (
            "slide the block to the target",
            "push the puck to the goal",
            "push the block across the table onto the target",
        ),
    ),
    SuiteTask(
        "drawer-open",
        "open drawer",
        "exact",
        (
            "open the drawer",
            "pull the drawer open",
            "grip the drawer handle and pull it out",
        ),
    ),
    SuiteTask(
        "shelf-place",
        "money in safe",
        "partial",
        (
            "put the block on the shelf",
            "pick up the block and place it on the shelf",
            "place the block onto the cabinet shelf",
        ),
    ),
    SuiteTask(
        "peg-insert-side",
        "place wine",
        "partial",
        (
            "insert the peg into the hole",
            "pick up the peg and slide it into the rack",
            "place the peg sideways into the hole",
        ),
    ),
    SuiteTask(
        "sweep-into",
        "sweep to pan",
        "close",
        (
            "sweep the puck into the hole",
            "push the puck into the hole",
            "sweep the object into the opening",
        ),
    ),
    SuiteTask(
        "pick-out-of-hole",
        "meat off grill",
        "partial",
        (
            "take the object out of the hole",
            "pick the object out of the hole and lift it to the goal",
            "lift the object out of its slot",
        ),
    ),
    SuiteTask(
        "assembly",
        "phone on base",
        "partial",
        (
            "put the ring on the peg",
            "pick up the ring and place it onto the post",
            "fit the ring over the peg",
        ),
    ),
    SuiteTask(
        "disassemble",
        "lid off pan",
        "close",
        (
            "take the ring off the peg",
            "lift the ring off the post",
            "remove the ring from the peg",
        ),
    ),
    SuiteTask(
        "door-close",
        "close microwave",
        "close",
        (
            "close the door",
            "push the door shut",
            "swing the door closed",
        ),
    ),
    SuiteTask(
        "box-close",
        "close box",
        "close",
        (
            "close the box",
            "put the lid on the box",
            "pick up the lid and cover the box",
        ),
    ),
    SuiteTask(
        "basketball",
        "ball in hoop",
        "exact",
        (
            "put the ball in the hoop",
            "dunk the ball into the basket",
            "pick up the ball and drop it through the hoop",
        ),
    ),
    SuiteTask(
        "button-press",
        "push button",
        "close",
        (
            "push the button",
            "press the button",
            "press the button in with the gripper",
        ),
    ),
    SuiteTask(
        "pick-place",
        "lift block",
        "close",
        (
            "lift the block to the target",
            "pick up the puck and move it to the goal",
            "grasp the block and raise it to the target",
        ),
    ),
    SuiteTask(
        "dial-turn",
        "close jar",
        "weak",
        (
            "turn the dial",
            "rotate the dial",
            "twist the dial around",
        ),
    ),
)

TASKS = {task.name: task for task in SUITE}
