"""The nine objects of the paper's real Kuka experiment (named after their YCB models) and the two containers.

Shapes, proportions and colours resemble the YCB objects; sizes are scaled to about 3/4 so that every object fits
the WSG50's 11 cm stroke across its grasp side and lies inside a container. Each object also says where a
top-down grasp holds it: the height of the tool centre above its base, and the yaw symmetry of its grasp.
"""

from __future__ import annotations

from dataclasses import dataclass

from vkt_core.names import did_you_mean

RGBA = tuple[float, float, float, float]


@dataclass(frozen=True)
class ObjectShape:
    name: str  # as instructions say it: "chips can"
    kind: str  # box, cylinder, sphere, bottle (a box with a cap)
    size: tuple[float, float, float]  # box: x, y, z extents; cylinder/sphere: diameter, diameter, height
    rgba: RGBA
    mass: float
    grasp_height: float  # tool centre above the object's base when grasped
    symmetry: float  # yaw period of the grasp: pi for boxes (across their x extent), 0 for round objects

    @property
    def key(self) -> str:
        return self.name.replace(" ", "_")

    @property
    def footprint(self) -> float:
        """Radius of the circle that holds the object's base."""
        return 0.5 * (self.size[0] ** 2 + self.size[1] ** 2) ** 0.5


PI = 3.141592653589793
OBJECTS: dict[str, ObjectShape] = {
    o.key: o
    for o in (
        ObjectShape("crackers box", "box", (0.05, 0.12, 0.16), (0.85, 0.18, 0.12, 1), 0.30, 0.12, PI),
        ObjectShape("cup", "cylinder", (0.07, 0.07, 0.075), (0.20, 0.60, 0.65, 1), 0.10, 0.045, 0.0),
        ObjectShape("ball", "sphere", (0.066, 0.066, 0.066), (0.80, 0.90, 0.20, 1), 0.06, 0.033, 0.0),
        ObjectShape("chips can", "cylinder", (0.065, 0.065, 0.17), (0.55, 0.08, 0.15, 1), 0.20, 0.13, 0.0),
        ObjectShape("brick", "box", (0.05, 0.075, 0.05), (0.80, 0.35, 0.25, 1), 0.08, 0.03, PI),
        ObjectShape("tomato can", "cylinder", (0.066, 0.066, 0.10), (0.75, 0.10, 0.10, 1), 0.25, 0.065, 0.0),
        ObjectShape("mustard bottle", "bottle", (0.05, 0.08, 0.15), (0.95, 0.85, 0.10, 1), 0.25, 0.11, PI),
        ObjectShape("sugar box", "box", (0.035, 0.08, 0.14), (0.95, 0.92, 0.65, 1), 0.20, 0.10, PI),
        ObjectShape("orange", "sphere", (0.07, 0.07, 0.07), (1.00, 0.50, 0.05, 1), 0.10, 0.035, 0.0),
    )
}


@dataclass(frozen=True)
class ContainerShape:
    name: str  # "blue box"
    rgba: RGBA
    inner: float = 0.20  # inner side length, metres
    wall: float = 0.01
    height: float = 0.07

    @property
    def key(self) -> str:
        return self.name.replace(" ", "_")


CONTAINERS: dict[str, ContainerShape] = {
    c.key: c
    for c in (ContainerShape("blue box", (0.15, 0.30, 0.85, 1)), ContainerShape("red box", (0.85, 0.15, 0.15, 1)))
}


def _check(name: str, known: dict, what: str) -> str:
    key = name.replace(" ", "_")
    if key not in known:
        hint = did_you_mean(key.replace("_", " "), [v.name for v in known.values()], n=2)  # names as said
        names = ", ".join(repr(v.name) for v in known.values())
        raise ValueError(f"kuka: unknown {what} {name!r}{hint} (known: {names})")
    return key


def task_name(obj: str, container: str) -> str:
    """The task of putting `obj` into `container`, e.g. ("cup", "blue box") -> "cup_into_blue_box"."""
    return f"{_check(obj, OBJECTS, 'object')}_into_{_check(container, CONTAINERS, 'container')}"


def parse_task(task: str) -> tuple[str, str]:
    """(object key, container key) of a task name, or a ValueError naming what is unknown."""
    obj, sep, container = task.partition("_into_")
    if not sep:
        raise ValueError(f"kuka: task {task!r} must read '<object>_into_<container>', e.g. 'cup_into_blue_box'")
    return _check(obj, OBJECTS, "object"), _check(container, CONTAINERS, "container")


def instruction(obj: str, container: str) -> str:
    return f"put the {OBJECTS[obj].name} into the {CONTAINERS[container].name}"


TASKS: tuple[str, ...] = tuple(task_name(o, c) for o in OBJECTS for c in CONTAINERS)
