"""The desk of the Calvin-protocol tabletop, as data: every dimension, and the URDF text built from them.

World frame = the Panda's base frame (the robot stands at the origin, +x towards the desk, +y to its left,
z up; the desk top is the plane z = 0). The desk is one fixed articulated body:

    drawer   under the desk top, its front facing the robot; prismatic, pulled towards the robot (-x)
    slider   a sliding door on the front of the cabinet at the back of the desk; prismatic along y (+y = left)
    button   a push button on the desk; pressing it toggles the green LED beside it
    switch   a lever on the desk, rotating about y; tilted forward (+x) the light bulb on the cabinet is on
    led, bulb  fixed links whose colour shows their state

Blocks (red, blue, pink) are separate bodies. Geometry is chosen so that a top-down Panda gripper reaches every
handle: the drawer handle leaves a 5.75 cm slot that the closed fingers hook into, the door handle stands 5 cm
proud of the door, and nothing the hand passes over stands taller than the cabinet.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

Vec3 = tuple[float, float, float]
RGBA = tuple[float, float, float, float]

WOOD: RGBA = (0.62, 0.47, 0.33, 1.0)
CABINET: RGBA = (0.83, 0.82, 0.78, 1.0)
DRAWER: RGBA = (0.50, 0.36, 0.26, 1.0)
HANDLE: RGBA = (0.25, 0.25, 0.27, 1.0)
DOOR: RGBA = (0.35, 0.50, 0.62, 1.0)
LED_OFF: RGBA = (0.15, 0.25, 0.15, 1.0)
LED_ON: RGBA = (0.1, 1.0, 0.1, 1.0)
BULB_OFF: RGBA = (0.75, 0.75, 0.70, 1.0)
BULB_ON: RGBA = (1.0, 0.95, 0.2, 1.0)

# --- desk top and drawer -------------------------------------------------------------------------------------
TABLE_X = (0.32, 0.90)
TABLE_Y = (-0.56, 0.56)
TABLE_THICKNESS = 0.04
DRAWER_Y = (0.16, 0.46)  # outer walls
DRAWER_X = (0.305, 0.55)  # tray outer x range when closed (back wall at the far end)
DRAWER_FLOOR_Z = -0.14  # top of the tray floor
DRAWER_WALL_TOP = -0.05
DRAWER_FRONT_X = 0.285  # the front panel's face towards the robot, when closed
DRAWER_HANDLE_X = 0.22  # centre of the handle bar (1.5 cm square), when closed
DRAWER_HANDLE_Z = -0.095
DRAWER_HANDLE_Y = (0.265, 0.355)  # the posts; the bar spans them
DRAWER_TRAVEL = 0.18
DRAWER_OPEN = 0.16  # the joint position of an open drawer at reset
DRAWER_IS_OPEN = 0.10  # the drawer counts as open beyond this

# --- cabinet and sliding door ----------------------------------------------------------------------------------
CABINET_X = (0.70, 0.88)
CABINET_Y = (-0.06, 0.50)
CABINET_TOP_Z = 0.28
DOOR_X = (0.68, 0.695)
DOOR_HALF_WIDTH = 0.13
DOOR_Y0 = 0.09  # door centre at joint position 0 ("right")
DOOR_HEIGHT = (0.01, 0.25)
DOOR_HANDLE_X = 0.6225  # centre of the vertical handle bar (1.5 cm square)
DOOR_HANDLE_Z = (0.08, 0.18)
SLIDER_TRAVEL = 0.25  # joint position 0.25 = door at the left
SLIDER_IS_LEFT = 0.125

# --- button, LED, switch, bulb ---------------------------------------------------------------------------------
BUTTON_XY = (0.55, -0.44)
BUTTON_HOUSING = ((0.50, 0.60), (-0.50, -0.38), 0.02)  # x range, y range, height
BUTTON_RADIUS = 0.025
BUTTON_TOP_Z = 0.04  # at rest
BUTTON_TRAVEL = 0.014
BUTTON_PRESSED = -0.009  # joint position below which the button counts as pressed
LED_XYZ = (0.55, -0.395, 0.025)
SWITCH_XY = (0.42, -0.44)  # the lever's pivot, on a base 2 cm tall
SWITCH_PIVOT_Z = 0.02
SWITCH_LENGTH = 0.12
SWITCH_LIMIT = 0.5
SWITCH_RESET = 0.35  # |angle| at reset; the bulb is on while the lever tilts forward (angle > 0)
BULB_XYZ = (0.79, -0.02, CABINET_TOP_Z + 0.07)
BULB_RADIUS = 0.03


@dataclass(frozen=True)
class BlockShape:
    color: str
    size: Vec3  # full extents x, y, z in the block's frame
    rgba: RGBA
    grasp_symmetry: float  # yaw period of graspable faces: pi/2 for square sections, pi for elongated ones


BLOCKS: dict[str, BlockShape] = {
    "red": BlockShape("red", (0.05, 0.05, 0.05), (0.85, 0.12, 0.10, 1.0), 1.5707963267948966),
    "blue": BlockShape("blue", (0.09, 0.045, 0.045), (0.12, 0.25, 0.85, 1.0), 3.141592653589793),
    "pink": BlockShape("pink", (0.06, 0.06, 0.04), (0.95, 0.45, 0.70, 1.0), 1.5707963267948966),
}
BLOCK_AREA_X = (0.38, 0.50)  # where blocks start, and the free spots unstacked blocks are put on
BLOCK_AREA_Y = (-0.26, 0.14)
BLOCK_MIN_DISTANCE = 0.11  # between block centres at reset


@dataclass(frozen=True)
class InitialState:
    """What a reset draws from its seed, before physics settles it: Calvin varies fixtures and block places."""

    drawer: float
    slider: float
    switch: float
    led: bool
    blocks: dict[str, tuple[float, float, float]]  # colour -> x, y, yaw on the desk top


def initial_state(seed: int) -> InitialState:
    """The seeded start of an episode: each fixture open/closed or on/off with probability 1/2, blocks at random
    places at least BLOCK_MIN_DISTANCE apart. A pure function, so chains can be sampled without a simulator."""
    rng = np.random.default_rng(seed)
    drawer = DRAWER_OPEN if rng.random() < 0.5 else 0.0
    slider = SLIDER_TRAVEL if rng.random() < 0.5 else 0.0
    switch = SWITCH_RESET * (1 if rng.random() < 0.5 else -1)
    led = bool(rng.random() < 0.5)
    placed: dict[str, tuple[float, float, float]] = {}
    while len(placed) < len(BLOCKS):
        x, y = rng.uniform(*BLOCK_AREA_X), rng.uniform(*BLOCK_AREA_Y)
        if all(np.hypot(x - px, y - py) >= BLOCK_MIN_DISTANCE for px, py, _ in placed.values()):
            placed[list(BLOCKS)[len(placed)]] = (x, y, rng.uniform(-np.pi / 2, np.pi / 2))
    return InitialState(drawer, slider, switch, led, placed)


def drawer_interior(q: float) -> tuple[tuple[float, float], tuple[float, float], float]:
    """x range, y range and floor height of the drawer's inside with the drawer pulled out by q."""
    wall = 0.01
    return ((DRAWER_X[0] + wall - q, DRAWER_X[1] - wall - q), (DRAWER_Y[0] + wall, DRAWER_Y[1] - wall), DRAWER_FLOOR_Z)


# --- URDF text ---------------------------------------------------------------------------------------------
def _material(rgba: RGBA) -> str:
    values = " ".join(f"{v:g}" for v in rgba)
    return f'<material name="rgba {values}"><color rgba="{values}"/></material>'


def _shape(geometry: str, xyz: Vec3, rgba: RGBA, collide: bool = True, rpy: Vec3 = (0, 0, 0)) -> str:
    origin = f'<origin xyz="{xyz[0]:.5f} {xyz[1]:.5f} {xyz[2]:.5f}" rpy="{rpy[0]} {rpy[1]} {rpy[2]}"/>'
    visual = f"<visual>{origin}<geometry>{geometry}</geometry>{_material(rgba)}</visual>"
    return visual + (f"<collision>{origin}<geometry>{geometry}</geometry></collision>" if collide else "")


def box(lo: Vec3, hi: Vec3, rgba: RGBA, collide: bool = True) -> str:
    """An axis-aligned box between two corners (in the link's frame)."""
    size = " ".join(f"{h - lo_:.5f}" for lo_, h in zip(lo, hi, strict=True))
    centre = tuple((a + b) / 2 for a, b in zip(lo, hi, strict=True))
    return _shape(f'<box size="{size}"/>', centre, rgba, collide)


def cylinder(xyz: Vec3, radius: float, length: float, rgba: RGBA, collide: bool = True) -> str:
    return _shape(f'<cylinder radius="{radius}" length="{length}"/>', xyz, rgba, collide)


def sphere(xyz: Vec3, radius: float, rgba: RGBA, collide: bool = True) -> str:
    return _shape(f'<sphere radius="{radius}"/>', xyz, rgba, collide)


def link(name: str, shapes: list[str], mass: float = 0.0) -> str:
    i = mass * 1e-3 + 1e-5
    inertia = f'<inertia ixx="{i}" ixy="0" ixz="0" iyy="{i}" iyz="0" izz="{i}"/>'
    return f'<link name="{name}"><inertial><mass value="{mass}"/>{inertia}</inertial>{"".join(shapes)}</link>'


def joint(name: str, kind: str, parent: str, child: str, xyz: Vec3, axis: Vec3 = (1, 0, 0), limit=(0.0, 0.0)) -> str:
    text = f'<joint name="{name}" type="{kind}"><parent link="{parent}"/><child link="{child}"/>'
    text += f'<origin xyz="{xyz[0]} {xyz[1]} {xyz[2]}" rpy="0 0 0"/><axis xyz="{axis[0]} {axis[1]} {axis[2]}"/>'
    if kind != "fixed":
        text += f'<limit lower="{limit[0]}" upper="{limit[1]}" effort="100" velocity="2"/>'
    return text + "</joint>"


def desk_urdf() -> str:
    """The desk with its drawer, sliding door, button, switch, LED and bulb (links in this order)."""
    t = TABLE_THICKNESS
    cx, cy, top = CABINET_X, CABINET_Y, CABINET_TOP_Z
    hx, hy, hh = BUTTON_HOUSING
    desk = [
        box((TABLE_X[0], TABLE_Y[0], -t), (TABLE_X[1], TABLE_Y[1], 0.0), WOOD),
        box((cx[1] - 0.02, cy[0], 0.0), (cx[1], cy[1], top), CABINET),  # back
        box((cx[0], cy[0], top - 0.02), (cx[1], cy[1], top), CABINET),  # top board
        box((cx[0], cy[0], 0.0), (cx[1], cy[0] + 0.02, top), CABINET),  # right wall
        box((cx[0], cy[1] - 0.02, 0.0), (cx[1], cy[1], top), CABINET),  # left wall
        box((hx[0], hy[0], 0.0), (hx[1], hy[1], hh), CABINET),  # button housing
        box(
            (SWITCH_XY[0] - 0.03, SWITCH_XY[1] - 0.02, 0.0),
            (SWITCH_XY[0] + 0.03, SWITCH_XY[1] + 0.02, SWITCH_PIVOT_Z),
            CABINET,
        ),
        cylinder((BULB_XYZ[0], BULB_XYZ[1], top + 0.02), 0.012, 0.04, HANDLE),  # bulb socket
        # drawer guides under the desk top, so the drawer hangs at its height
        box((DRAWER_X[0], DRAWER_Y[0] - 0.02, DRAWER_FLOOR_Z - 0.03), (TABLE_X[1] - 0.1, DRAWER_Y[0], -t), CABINET),
        box((DRAWER_X[0], DRAWER_Y[1], DRAWER_FLOOR_Z - 0.03), (TABLE_X[1] - 0.1, DRAWER_Y[1] + 0.02, -t), CABINET),
    ]
    # the drawer, in its own frame = the desk frame when closed
    x0, x1 = DRAWER_X
    y0, y1 = DRAWER_Y
    fz, wz, w = DRAWER_FLOOR_Z, DRAWER_WALL_TOP, 0.01
    hy0, hy1 = DRAWER_HANDLE_Y
    hx_, hz = DRAWER_HANDLE_X, DRAWER_HANDLE_Z
    drawer = [
        box((x0, y0, fz - w), (x1, y1, fz), DRAWER),
        box((x0, y0, fz), (x1, y0 + w, wz), DRAWER),
        box((x0, y1 - w, fz), (x1, y1, wz), DRAWER),
        box((x1 - w, y0, fz), (x1, y1, wz), DRAWER),
        box((DRAWER_FRONT_X, y0 - 0.01, fz - 0.02), (x0 + w, y1 + 0.01, -t - 0.005), DRAWER),  # front panel
        box((hx_ - 0.0075, hy0 - 0.005, hz - 0.0075), (hx_ + 0.0075, hy1 + 0.005, hz + 0.0075), HANDLE),
        box((hx_ - 0.0075, hy0 - 0.005, hz - 0.0075), (DRAWER_FRONT_X, hy0 + 0.005, hz + 0.0075), HANDLE),
        box((hx_ - 0.0075, hy1 - 0.005, hz - 0.0075), (DRAWER_FRONT_X, hy1 + 0.005, hz + 0.0075), HANDLE),
    ]
    # the door, in its own frame: centred at y = 0 (the joint puts it at DOOR_Y0 + q)
    d = DOOR_HALF_WIDTH
    door = [
        box((DOOR_X[0], -d, DOOR_HEIGHT[0]), (DOOR_X[1], d, DOOR_HEIGHT[1]), DOOR),
        box(
            (DOOR_HANDLE_X - 0.0075, -0.0075, DOOR_HANDLE_Z[0]),
            (DOOR_HANDLE_X + 0.0075, 0.0075, DOOR_HANDLE_Z[1]),
            HANDLE,
        ),
        box((DOOR_HANDLE_X - 0.0075, -0.005, DOOR_HANDLE_Z[0]), (DOOR_X[0], 0.005, DOOR_HANDLE_Z[0] + 0.012), HANDLE),
        box((DOOR_HANDLE_X - 0.0075, -0.005, DOOR_HANDLE_Z[1] - 0.012), (DOOR_X[0], 0.005, DOOR_HANDLE_Z[1]), HANDLE),
    ]
    lever = [
        box((-0.006, -0.006, 0.0), (0.006, 0.006, SWITCH_LENGTH), HANDLE),
        sphere((0.0, 0.0, SWITCH_LENGTH), 0.014, (0.9, 0.9, 0.9, 1.0)),
    ]
    parts = [
        link("desk", desk),
        link("drawer", drawer, mass=1.0),
        joint("drawer_joint", "prismatic", "desk", "drawer", (0, 0, 0), (-1, 0, 0), (0.0, DRAWER_TRAVEL)),
        link("slider", door, mass=1.0),
        joint("slider_joint", "prismatic", "desk", "slider", (0, DOOR_Y0, 0), (0, 1, 0), (0.0, SLIDER_TRAVEL)),
        link(
            "button", [cylinder((0, 0, BUTTON_TOP_Z - hh - 0.01), BUTTON_RADIUS, 0.02, (0.85, 0.15, 0.15, 1.0))], 0.05
        ),
        joint("button_joint", "prismatic", "desk", "button", (*BUTTON_XY, hh), (0, 0, 1), (-BUTTON_TRAVEL, 0.0)),
        link("switch", lever, mass=0.1),
        joint(
            "switch_joint",
            "revolute",
            "desk",
            "switch",
            (*SWITCH_XY, SWITCH_PIVOT_Z),
            (0, 1, 0),
            (-SWITCH_LIMIT, SWITCH_LIMIT),
        ),
        link("led", [box((-0.012, -0.008, -0.005), (0.012, 0.008, 0.005), LED_OFF, collide=False)], 0.01),
        joint("led_joint", "fixed", "desk", "led", LED_XYZ),
        link("bulb", [sphere((0, 0, 0), BULB_RADIUS, BULB_OFF, collide=False)], 0.01),
        joint("bulb_joint", "fixed", "desk", "bulb", BULB_XYZ),
    ]
    return _document("calvin_desk", parts)


def block_urdf(shape: BlockShape) -> str:
    lo = tuple(-s / 2 for s in shape.size)
    hi = tuple(s / 2 for s in shape.size)
    contact = (
        '<contact><lateral_friction value="1.0"/><rolling_friction value="0.0001"/>'
        '<spinning_friction value="0.001"/></contact>'
    )
    body = link(f"{shape.color}_block", [box(lo, hi, shape.rgba)], mass=0.08).replace("</link>", contact + "</link>")
    return _document(f"{shape.color}_block", [body])


def _document(name: str, parts: list[str]) -> str:
    """One element per line: PyBullet's URDF reader fails on very long lines."""
    text = f'<?xml version="1.0"?><robot name="{name}">{"".join(parts)}</robot>'
    return text.replace("><", ">\n<")
