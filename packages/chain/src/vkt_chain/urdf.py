"""URDF and xacro -> pytorch-kinematics frame tree.

A robot description carries much that moves no frame: meshes, inertias, materials, transmissions, Gazebo and
ros2_control blocks. pytorch-kinematics' URDF reader parses all of it and stops at any flaw in it (a
`${reduction}` left unexpanded in a transmission, a geometry with two shapes), so the file is first cut down to
its kinematic tree: the link names and, for each joint, its name, type, parent, child, origin, axis and limits.
That tree is checked here, with errors that name the link or joint. What was cut and might matter to a reader
(anything but well-formed standard URDF: transmissions, Gazebo and ROS control blocks, unknown tags, malformed
visuals, collisions and inertials, meshes whose files are not found) is logged in one warning per file.

`.xacro` files are compiled first, without ROS, by xacrodoc (the ROS xacro processor, with `$(find PKG)` looking
packages up in ROS_PACKAGE_PATH and in the folders above the file); `xacro_args` are the file's `<xacro:arg>`s.
"""

from __future__ import annotations

import contextlib
import logging
import math
import xml.etree.ElementTree as ET
from collections.abc import Mapping
from pathlib import Path

import pytorch_kinematics as pk
from xacrodoc import XacroDoc, packages

log = logging.getLogger(__name__)

URDF_SUFFIXES = (".urdf",)
XACRO_SUFFIXES = (".xacro",)
PYBULLET_LINE = 8191  # PyBullet reads a URDF in lines of at most this many characters, joined by line breaks
JOINT_TYPES = ("revolute", "continuous", "prismatic", "fixed")  # the ones pytorch-kinematics models
_MOVING = ("revolute", "continuous", "prismatic")
# Standard URDF (with PyBullet's <contact> and the old <joint_properties>) that has no part in the kinematics:
# left out without a word when well-formed. The kinematic elements are link and joint, and a joint's origin,
# parent, child, axis and limit.
_QUIET = {
    "robot": {"material"},
    "link": {"visual", "collision", "inertial", "contact"},
    "joint": {"dynamics", "calibration", "safety_controller", "mimic", "joint_properties"},
}
_JOINT_KINEMATICS = {"origin", "parent", "child", "axis", "limit"}
# How many numbers each numeric attribute of the left-out elements holds, (tag, attribute) -> count.
_NUMBERS = {
    ("origin", "xyz"): 3,
    ("origin", "rpy"): 3,
    ("mass", "value"): 1,
    **{("inertia", a): 1 for a in ("ixx", "ixy", "ixz", "iyy", "iyz", "izz")},
    ("box", "size"): 3,
    ("cylinder", "radius"): 1,
    ("cylinder", "length"): 1,
    ("sphere", "radius"): 1,
    ("capsule", "radius"): 1,
    ("capsule", "length"): 1,
    ("mesh", "scale"): 3,
    ("color", "rgba"): 4,
    **{(tag, a): 1 for tag in ("dynamics", "joint_properties") for a in ("damping", "friction")},
    ("calibration", "rising"): 1,
    ("calibration", "falling"): 1,
    **{("safety_controller", a): 1 for a in ("soft_lower_limit", "soft_upper_limit", "k_position", "k_velocity")},
    ("mimic", "multiplier"): 1,
    ("mimic", "offset"): 1,
    ("limit", "effort"): 1,
    ("limit", "velocity"): 1,
}


def build_urdf_kinematics(path: Path, xacro_args: Mapping[str, str] | None = None) -> pk.Chain:
    """The kinematic tree of a URDF or xacro file; `xacro_args` only for a xacro."""
    robot, ignored = kinematic_tree(path, xacro_args)
    if ignored:
        log.warning("%s: ignored what does not change the kinematics: %s", path, _summary(ignored))
    try:
        return pk.build_chain_from_urdf(ET.tostring(robot, encoding="unicode"))
    except Exception as err:  # the URDF parser raises bare Exceptions
        raise ValueError(f"malformed URDF {path}: {err}") from err


def kinematic_tree(path: Path, xacro_args: Mapping[str, str] | None = None) -> tuple[ET.Element, dict[str, list[str]]]:
    """The file cut down to its checked kinematic tree (a `<robot>` element), and what was left out that a
    reader might miss: a description ("2 <transmission>", "malformed <inertial>") -> the names or reasons."""
    document = _document(path, xacro_args)
    name = document.get("name", path.stem)
    ignored: dict[str, list[str]] = {}
    robot = ET.Element("robot", name=name)
    links: list[str] = []
    joints: list[ET.Element] = []
    for element in document:
        if element.tag == "link":
            links.append(_link(element, path, ignored))
        elif element.tag == "joint":
            joints.append(_joint(element, path, ignored))
        elif element.tag in _QUIET["robot"]:
            _note_flaws(element, f"<{element.tag}> {element.get('name')!r}", ignored)
        else:
            ignored.setdefault(f"<{element.tag}>", []).append(element.get("name", ""))
    _check_tree(links, joints, path)
    for link in links:
        ET.SubElement(robot, "link", name=link)
    robot.extend(joints)
    return robot, ignored


def standalone_urdf(path: Path, xacro_args: Mapping[str, str] | None = None) -> str:
    """The whole URDF (compiled when `path` is a xacro) with every mesh that is found named by its absolute
    path, so that a simulator loads it from any folder, one element a line: PyBullet cuts longer lines than
    PYBULLET_LINE into pieces joined by line breaks, which break the tags they fall in."""
    document = _document(path, xacro_args)
    for mesh in document.iter("mesh"):
        found = _mesh_file(mesh.get("filename", ""), path.parent)
        if found is not None:
            mesh.set("filename", str(found))
    ET.indent(document)
    return ET.tostring(document, encoding="unicode")


# --- reading ------------------------------------------------------------------------------------------------
def _document(path: Path, xacro_args: Mapping[str, str] | None) -> ET.Element:
    _look_for_packages_from(path)
    if path.suffix.lower() in XACRO_SUFFIXES:
        text = compile_xacro(path, xacro_args or {})
    elif xacro_args:
        raise ValueError(f"robot model {path}: xacro_args apply to {'/'.join(XACRO_SUFFIXES)} files only")
    else:
        text = path.read_bytes().rstrip(b"\0")  # some exporters end the file with a C string's NUL
    try:
        document = ET.fromstring(text)
    except ET.ParseError as err:
        raise ValueError(f"malformed URDF {path}: {err}") from err
    if document.tag != "robot":
        raise ValueError(f"malformed URDF {path}: the root element is <{document.tag}>, expected <robot>")
    return document


def compile_xacro(path: Path, args: Mapping[str, str]) -> str:
    """The URDF text of a xacro file; every name in `args` must be an argument the file declares or reads."""
    given = _ArgsSeen(args)
    try:  # included rather than read, so that the file's own relative includes resolve from its folder
        document = XacroDoc.from_includes([str(path.resolve())], subargs=given, resolve_packages=False)
    except Exception as err:  # xacro raises XacroException, NameError and XML errors; xacrodoc its own
        raise ValueError(f"xacro {path}: {' '.join(str(err).split())}") from err
    unknown = sorted(set(args) - given.seen)
    if unknown:
        known = sorted(given.seen - set(args))
        raise ValueError(f"xacro {path}: xacro_args {unknown} are not arguments of the file; it has {known}")
    return document.dom.toxml()


class _ArgsSeen(dict):
    """xacro's argument table that records which names the file asked for: an `<xacro:arg>` declaration asks
    whether the name was given, `$(arg name)` reads it."""

    def __init__(self, args: Mapping[str, str]):
        super().__init__(args)
        self.seen: set[str] = set()

    def __contains__(self, name) -> bool:
        self.seen.add(name)
        return super().__contains__(name)

    def __getitem__(self, name):
        self.seen.add(name)
        return super().__getitem__(name)


def _look_for_packages_from(path: Path) -> None:
    """xacrodoc's package look-up (ROS_PACKAGE_PATH, ament where installed), plus the packages (package.xml)
    that hold `path`; reset first, so that another file's packages of the same name do not linger."""
    packages.reset()
    packages.walk_up_from(path.resolve())


def _mesh_file(uri: str, folder: Path) -> Path | None:
    """The file a mesh URI names: a path (relative to the URDF's folder), file://, or package:// (and Gazebo's
    model://) in a package found by name or, as PyBullet does, in the URDF's folder or one above it."""
    scheme, sep, rest = uri.partition("://")
    if not sep:
        candidates = [folder / uri]
    elif scheme == "file":
        candidates = [Path(rest), folder / rest]
    elif scheme in ("package", "model"):
        package, _, inner = rest.partition("/")
        candidates = [above / rest for above in (folder.resolve(), *folder.resolve().parents)]
        with contextlib.suppress(packages.PackageNotFoundError):
            candidates.insert(0, Path(packages.get_path(package)) / inner)
    else:  # http:// and the like: nothing to read offline
        return None
    return next((c.resolve() for c in candidates if c.is_file()), None)


# --- the kinematic part, checked ----------------------------------------------------------------------------
def _link(element: ET.Element, path: Path, ignored: dict[str, list[str]]) -> str:
    name = element.get("name")
    if not name:
        raise ValueError(f"malformed URDF {path}: a <link> has no name")
    for child in element:
        if child.tag in _QUIET["link"]:
            what = f"<{child.tag}> of link {name!r}"
            if not _note_flaws(child, what, ignored):
                for mesh in child.iter("mesh"):
                    if _mesh_file(mesh.get("filename", ""), path.parent) is None:
                        ignored.setdefault("meshes not found", []).append(mesh.get("filename", ""))
        else:
            ignored.setdefault(f"<{child.tag}> in links", []).append(name)
    return name


def _joint(element: ET.Element, path: Path, ignored: dict[str, list[str]]) -> ET.Element:
    name = element.get("name")
    if not name:
        raise ValueError(f"malformed URDF {path}: a <joint> has no name")
    kind = element.get("type")
    if kind not in JOINT_TYPES:
        raise ValueError(
            f"malformed URDF {path}: joint {name!r} is of type {kind!r}; expected one of {', '.join(JOINT_TYPES)}"
        )
    joint = ET.Element("joint", name=name, type=kind)
    for end in ("parent", "child"):
        found = element.find(end)
        if found is None or not found.get("link"):
            raise ValueError(f"malformed URDF {path}: joint {name!r} has no <{end} link=...>")
        ET.SubElement(joint, end, link=found.get("link"))
    origin = element.find("origin")
    origin = origin if origin is not None else ET.Element("origin")
    where = f"joint {name!r}: origin"
    ET.SubElement(
        joint,
        "origin",
        xyz=_vector(origin.get("xyz", "0 0 0"), 3, f"{where} xyz", path),
        rpy=_vector(origin.get("rpy", "0 0 0"), 3, f"{where} rpy", path),
    )
    axis = element.find("axis")
    xyz = _vector(axis.get("xyz", "1 0 0") if axis is not None else "1 0 0", 3, f"joint {name!r}: axis", path)
    if kind in _MOVING and not any(float(x) for x in xyz.split()):
        raise ValueError(f"malformed URDF {path}: joint {name!r}: the axis is the zero vector")
    ET.SubElement(joint, "axis", xyz=xyz)  # written out: URDF's default is x, pytorch-kinematics' z
    limit = element.find("limit")
    if limit is not None:
        lower = _vector(limit.get("lower", "0"), 1, f"joint {name!r}: limit lower", path)
        upper = _vector(limit.get("upper", "0"), 1, f"joint {name!r}: limit upper", path)
        # pytorch-kinematics requires effort and velocity; vkt_chain reads neither
        ET.SubElement(joint, "limit", lower=lower, upper=upper, effort="0", velocity="0")
        _note_numbers(limit, f"limit of joint {name!r}", ignored)
    for child in element:
        if child.tag in _QUIET["joint"]:
            _note_flaws(child, f"<{child.tag}> of joint {name!r}", ignored)
        elif child.tag not in _JOINT_KINEMATICS:
            ignored.setdefault(f"<{child.tag}> in joints", []).append(name)
    return joint


def _vector(text: str, count: int, what: str, path: Path) -> str:
    if _numbers(text, count) is None:
        hint = " (an unexpanded xacro expression: load the .xacro source instead)" if "$" in text else ""
        raise ValueError(f"malformed URDF {path}: {what} {text!r} must be {count} finite numbers{hint}")
    return " ".join(text.split())


def _check_tree(links: list[str], joints: list[ET.Element], path: Path) -> None:
    """One root link, every joint between known links, each link the child of at most one joint, no cycle."""
    if len(set(links)) != len(links):
        twice = sorted({n for n in links if links.count(n) > 1})
        raise ValueError(f"malformed URDF {path}: links {twice} are defined more than once")
    names = [j.get("name") for j in joints]
    if len(set(names)) != len(names):
        twice = sorted({n for n in names if names.count(n) > 1})
        raise ValueError(f"malformed URDF {path}: joints {twice} are defined more than once")
    if not joints:
        raise ValueError(f"malformed URDF {path}: no joint; a robot model needs at least one")
    parent_joint: dict[str, str] = {}
    children: dict[str, list[str]] = {}
    for joint in joints:
        name, parent, child = joint.get("name"), joint.find("parent").get("link"), joint.find("child").get("link")
        for end, link in (("parent", parent), ("child", child)):
            if link not in links:
                raise ValueError(f"malformed URDF {path}: joint {name!r}: {end} link {link!r} is not a link of it")
        if child in parent_joint:
            first = parent_joint[child]
            raise ValueError(
                f"malformed URDF {path}: link {child!r} is the child of two joints, {first!r} and {name!r}"
            )
        parent_joint[child] = name
        children.setdefault(parent, []).append(child)
    roots = [link for link in links if link not in parent_joint]
    if len(roots) > 1:
        raise ValueError(f"malformed URDF {path}: several root links {roots}; a robot has one (join them by joints)")
    reached, stack = set(roots), list(roots)
    while stack:
        for child in children.get(stack.pop(), []):
            reached.add(child)
            stack.append(child)
    cycle = [link for link in links if link not in reached]
    if cycle:
        raise ValueError(f"malformed URDF {path}: the joints between links {cycle} form a cycle")


# --- what is left out ---------------------------------------------------------------------------------------
def _note_flaws(element: ET.Element, what: str, ignored: dict[str, list[str]]) -> bool:
    """Record the first flaw of a left-out element under "malformed <tag>"; whether it had one."""
    flaws = _flaws(element)
    if flaws:
        ignored.setdefault(f"malformed <{element.tag}>", []).append(f"{what}: {flaws[0]}")
    return bool(flaws)


def _note_numbers(element: ET.Element, what: str, ignored: dict[str, list[str]]) -> None:
    for attribute in ("effort", "velocity"):
        flaw = _number_flaw(element, attribute)
        if flaw:
            ignored.setdefault("malformed <limit> effort or velocity", []).append(f"{what}: {flaw}")


def _flaws(element: ET.Element) -> list[str]:
    flaws = []
    for node in element.iter():
        flaws.extend(flaw for attribute in node.attrib if (flaw := _number_flaw(node, attribute)))
        if node.tag == "geometry" and len(node) != 1:
            flaws.append(f"<geometry> holds {len(node)} shapes, expected one")
        if node.tag == "mesh" and not node.get("filename"):
            flaws.append("<mesh> has no filename")
    return flaws


def _number_flaw(node: ET.Element, attribute: str) -> str | None:
    count = _NUMBERS.get((node.tag, attribute))
    text = node.get(attribute)
    if count is None or text is None or _numbers(text, count) is not None:
        return None
    return f"{node.tag} {attribute}={text!r} is not {count} number{'s' if count > 1 else ''}"


def _numbers(text: str, count: int) -> list[float] | None:
    try:
        values = [float(x) for x in text.split()]
    except ValueError:
        return None
    return values if len(values) == count and all(math.isfinite(v) for v in values) else None


def _summary(ignored: dict[str, list[str]]) -> str:
    """'2 <transmission> (tran1, tran2); 1 malformed <inertial> (...)', three names at most per kind."""
    parts = []
    for what, items in ignored.items():
        named = [i for i in items if i]
        shown = ", ".join(named[:3]) + (", ..." if len(named) > 3 else "")
        parts.append(f"{len(items)} {what}" + (f" ({shown})" if shown else ""))
    return "; ".join(parts)
