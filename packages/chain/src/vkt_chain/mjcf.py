"""MJCF -> pytorch-kinematics frame tree.

MuJoCo compiles the file first (includes, defaults, meshes, relative paths), then the compiled body tree becomes
pytorch-kinematics frames: one frame per body, named after it, and one fixed frame per site. pytorch-kinematics'
own MJCF reader compiles from a string, so it loses relative includes, and it stops at free joints; this one
builds only the robot's subtrees and leaves the scene's free objects out.
"""

from __future__ import annotations

from pathlib import Path

import mujoco
import numpy as np
import pytorch_kinematics as pk
import pytorch_kinematics.transforms as tf
import torch
from pytorch_kinematics.frame import Frame, Joint, Link

_JOINT_TYPES = {mujoco.mjtJoint.mjJNT_HINGE: "revolute", mujoco.mjtJoint.mjJNT_SLIDE: "prismatic"}
WORLD = "world"
_F64 = {"dtype": torch.float64}  # built in float64; RobotModel converts to the dtype asked for


def load_mjcf_model(path: Path) -> mujoco.MjModel:
    try:
        return mujoco.MjModel.from_xml_path(str(path))
    except ValueError as err:  # MuJoCo reports XML and compile errors as ValueError
        raise ValueError(f"malformed MJCF {path}: {err}") from err


def build_mjcf_kinematics(path: Path, root_bodies: list[str] | None = None) -> pk.Chain:
    """The kinematic tree of the bodies `root_bodies` (default: every child of the world that is neither a
    mocap body nor carries a free joint in its subtree), under one fixed frame named "world"."""
    model = load_mjcf_model(path)
    data = mujoco.MjData(model)
    mujoco.mj_kinematics(model, data)  # world poses at qpos0, for roots attached below static bodies
    roots = [_body(model, name, path) for name in root_bodies] if root_bodies else _default_roots(model)
    if not roots:
        raise ValueError(f"MJCF {path}: no robot body found under the world; name root_bodies explicitly")
    world = Frame(WORLD, link=Link(WORLD), joint=Joint(WORLD + "_fixed"))
    for body in roots:
        parent = int(model.body_parentid[body])
        _check_static(model, parent, path)
        pose = _compose(data.xpos[parent], data.xquat[parent], model.body_pos[body], model.body_quat[body])
        _add_body(model, world, body, pose, path)
    names = list(_frame_names(world))
    twice = sorted({n for n in names if names.count(n) > 1})
    if twice:  # MuJoCo names bodies and sites apart; frames share one namespace
        raise ValueError(f"MJCF {path}: a body and a site share the names {twice}; choose root_bodies without them")
    return pk.Chain(world, **_F64)


def _frame_names(frame: Frame):
    yield frame.name
    for child in frame.children:
        yield from _frame_names(child)


def _body(model: mujoco.MjModel, name: str, path: Path) -> int:
    body_id = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, name)
    if body_id < 0:
        raise ValueError(f"MJCF {path}: unknown root body {name!r}")
    return body_id


def _default_roots(model: mujoco.MjModel) -> list[int]:
    def has_free_joint(body: int) -> bool:
        start, count = model.body_jntadr[body], model.body_jntnum[body]
        if any(model.jnt_type[j] == mujoco.mjtJoint.mjJNT_FREE for j in range(start, start + count)):
            return True
        return any(has_free_joint(c) for c in range(model.nbody) if c != body and model.body_parentid[c] == body)

    return [
        b
        for b in range(1, model.nbody)
        if model.body_parentid[b] == 0 and model.body_mocapid[b] < 0 and not has_free_joint(b)
    ]


def _check_static(model: mujoco.MjModel, body: int, path: Path) -> None:
    while body != 0:
        if model.body_jntnum[body] or model.body_mocapid[body] >= 0:
            name = model.body(body).name
            raise ValueError(f"MJCF {path}: a root body hangs below {name!r}, which moves; choose roots above it")
        body = int(model.body_parentid[body])


def _compose(pos_a, quat_a, pos_b, quat_b) -> tuple[np.ndarray, np.ndarray]:
    rot_a = np.zeros(9)
    mujoco.mju_quat2Mat(rot_a, np.asarray(quat_a, dtype=np.float64))
    quat = np.zeros(4)
    mujoco.mju_mulQuat(quat, np.asarray(quat_a, dtype=np.float64), np.asarray(quat_b, dtype=np.float64))
    return np.asarray(pos_a) + rot_a.reshape(3, 3) @ np.asarray(pos_b), quat


def _add_body(model: mujoco.MjModel, parent: Frame, body: int, pose, path: Path) -> None:
    """Frames of `body` under `parent`: one per joint (MuJoCo allows several per body), the last named after
    the body. A hinge at joint position p moves the body by T(p) R T(-p); the trailing T(-p) becomes the next
    frame's offset."""
    name = model.body(body).name
    pending = tf.Transform3d(pos=np.asarray(pose[0]), rot=np.asarray(pose[1]), **_F64)
    joints = list(range(model.body_jntadr[body], model.body_jntadr[body] + model.body_jntnum[body]))
    frame = None
    for k, j in enumerate(joints):
        joint = model.joint(j)
        kind = int(model.jnt_type[j])
        if kind not in _JOINT_TYPES:
            raise ValueError(
                f"MJCF {path}: joint {joint.name!r} of body {name!r} is a {mujoco.mjtJoint(kind).name}; "
                "a robot's joints must be hinge or slide (leave free objects out of root_bodies)"
            )
        p = np.asarray(model.jnt_pos[j], dtype=np.float64)
        last = k == len(joints) - 1 and not np.any(p)
        frame = Frame(
            name if last else f"{name}:{joint.name}",
            link=Link(name if last else f"{name}:{joint.name}", offset=pending),
            joint=Joint(
                joint.name,
                offset=tf.Transform3d(pos=p, **_F64),
                axis=np.asarray(model.jnt_axis[j], dtype=np.float64),
                joint_type=_JOINT_TYPES[kind],
                **_F64,
                limits=tuple(float(x) for x in model.jnt_range[j]) if model.jnt_limited[j] else None,
            ),
        )
        parent.add_child(frame)
        parent, pending = frame, tf.Transform3d(pos=-p, **_F64)
    if frame is None or frame.name != name:
        frame = Frame(name, link=Link(name, offset=pending), joint=Joint(name + "_fixed"))
        parent.add_child(frame)
    for site in range(model.nsite):
        if model.site_bodyid[site] == body:
            site_name = model.site(site).name
            offset = tf.Transform3d(pos=np.asarray(model.site_pos[site]), rot=np.asarray(model.site_quat[site]), **_F64)
            frame.add_child(Frame(site_name, link=Link(site_name, offset=offset), joint=Joint(site_name + "_fixed")))
    for child in range(model.nbody):
        if child != body and model.body_parentid[child] == body:
            _add_body(model, frame, child, (model.body_pos[child], model.body_quat[child]), path)
