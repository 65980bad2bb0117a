"""vkt_chain: the visual kinematic chain, the paper's action representation.

robot model (URDF/MJCF) -> kinematic chain (edges between frames) -> points along the links -> camera
projection -> point sets in pixels (or normalised to [-1, 1]) with a visibility mask -> drawn overlays.

    from vkt_chain import load_robot_spec, render_chain, Camera
    spec = load_robot_spec("panda")
    points = render_chain(spec.chain(), q, [front, left, right], n_points=100)   # (..., 3, 100, 2)
"""

import os

# MuJoCo's OpenGL backend, MUJOCO_GL (the Makefile's settings): headless software rendering (osmesa) unless the
# user chose another, such as egl; PYOPENGL_PLATFORM follows it (MuJoCo refuses EGL under another). pytorch-kinematics
# imports MuJoCo, which reads these at import time, so they are set before anything below is imported.
os.environ.setdefault("MUJOCO_GL", "osmesa")
os.environ.setdefault("PYOPENGL_PLATFORM", os.environ["MUJOCO_GL"])

from vkt_chain.agreement import ChainAgreement, chain_agreement
from vkt_chain.camera import Camera, Projection
from vkt_chain.chain import KeypointChain, KinematicChain, derive_chain, end_effector_chain, render_chain
from vkt_chain.draw import draw_point_sets, save_png
from vkt_chain.point_set import PointSet, project_points, sample_along_links
from vkt_chain.robot import ExtraFrame, RobotModel
from vkt_chain.spec import RobotSpec, load_robot_spec, robot_names

__all__ = [
    "Camera",
    "ChainAgreement",
    "ExtraFrame",
    "KeypointChain",
    "KinematicChain",
    "PointSet",
    "Projection",
    "RobotModel",
    "RobotSpec",
    "chain_agreement",
    "derive_chain",
    "draw_point_sets",
    "end_effector_chain",
    "load_robot_spec",
    "project_points",
    "render_chain",
    "robot_names",
    "sample_along_links",
    "save_png",
]
