"""The Kuka iiwa with a WSG50 parallel gripper, as one URDF, so that the chain ends in the gripper's fork.

The arm is pybullet_data's `kuka_iiwa/model.urdf` as shipped (the same kinematics as vkt_chain's `kuka_iiwa`);
the WSG50 is built from primitives with its real proportions (a 146 x 50 x 72 mm body on the flange, two
fingers of 110 mm total stroke). `compose_urdf` writes the combined file; the package ships its output
(`assets/iiwa_wsg50.urdf`, meshes referenced as package://pybullet_data/...) for vkt_chain's spec
`assets/iiwa_wsg50.yaml`, and the environment loads a copy whose mesh paths point into the installed
pybullet_data.
"""

from __future__ import annotations

import re
from pathlib import Path

ASSETS = Path(__file__).parent / "assets"
SPEC = ASSETS / "iiwa_wsg50.yaml"  # the vkt_chain robot spec the environment's `robot` names
URDF = ASSETS / "iiwa_wsg50.urdf"
PACKAGE_MESHES = "package://pybullet_data/kuka_iiwa/meshes"
FLANGE = 0.045  # the tool flange, along link 7's z axis
BODY = 0.072  # WSG50 body height: the fingers start here below the flange
FINGER = 0.07  # finger length
TCP = BODY + 0.055  # between the finger pads, 1.5 cm above the tips
STROKE = 0.055  # each finger: 0 (closed) .. 0.055 (open)
ARM_JOINTS = tuple(f"lbr_iiwa_joint_{i}" for i in range(1, 8))
FINGER_JOINTS = ("wsg50_finger_left_joint", "wsg50_finger_right_joint")


def _finger(side: str, sign: int) -> str:
    """The URDF of one WSG50 finger: a prismatic joint at the body's bottom, 6 mm off its centre and opening along
    y (`sign` 1, the left finger) or -y (-1, the right one), and its link."""
    y = f"{0.006 * sign:g}"
    return f"""  <joint name="wsg50_finger_{side}_joint" type="prismatic">
    <parent link="wsg50_base"/><child link="wsg50_finger_{side}"/><origin xyz="0 {y} {BODY}" rpy="0 0 0"/>
    <axis xyz="0 {sign} 0"/><limit lower="0" upper="{STROKE}" effort="60" velocity="0.4"/>
  </joint>
  <link name="wsg50_finger_{side}">
    <inertial><mass value="0.05"/><inertia ixx="0.0001" ixy="0" ixz="0" iyy="0.0001" iyz="0" izz="0.0001"/></inertial>
    <visual><origin xyz="0 {y} {FINGER / 2}"/><geometry><box size="0.025 0.012 {FINGER}"/></geometry>
      <material name="WSG finger"><color rgba="0.75 0.75 0.78 1"/></material></visual>
    <collision><origin xyz="0 {y} {FINGER / 2}"/><geometry><box size="0.025 0.012 {FINGER}"/></geometry></collision>
  </link>
"""


_GRIPPER = (
    f"""
  <joint name="wsg50_mount" type="fixed">
    <parent link="lbr_iiwa_link_7"/><child link="wsg50_base"/><origin xyz="0 0 {FLANGE}" rpy="0 0 3.141592653589793"/>
  </joint>
  <link name="wsg50_base">
    <inertial><mass value="0.5"/><inertia ixx="0.001" ixy="0" ixz="0" iyy="0.001" iyz="0" izz="0.001"/></inertial>
    <visual><origin xyz="0 0 {BODY / 2}"/><geometry><box size="0.05 0.146 {BODY}"/></geometry>
      <material name="WSG grey"><color rgba="0.3 0.3 0.32 1"/></material></visual>
    <collision><origin xyz="0 0 {BODY / 2}"/><geometry><box size="0.05 0.146 {BODY}"/></geometry></collision>
  </link>
"""
    + _finger("left", 1)
    + _finger("right", -1)
    + f"""  <joint name="wsg50_tcp_joint" type="fixed">
    <parent link="wsg50_base"/><child link="wsg50_tcp"/><origin xyz="0 0 {TCP}" rpy="0 0 0"/>
  </joint>
  <link name="wsg50_tcp">
    <inertial><mass value="0.001"/><inertia ixx="1e-6" ixy="0" ixz="0" iyy="1e-6" iyz="0" izz="1e-6"/></inertial>
  </link>
"""
)


def compose_urdf(arm_urdf: str, meshes: str = PACKAGE_MESHES) -> str:
    """The arm's URDF text with its mesh paths under `meshes` and the WSG50 attached to link 7."""
    text = re.sub(r'filename="meshes/', f'filename="{meshes}/', arm_urdf)
    text = text.replace('<robot name="lbr_iiwa"', '<robot name="lbr_iiwa_wsg50"', 1)
    note = "<!-- Composed by vkt_envs.kuka.robot.compose_urdf: pybullet_data's kuka_iiwa/model.urdf + a WSG50. -->"
    declaration = text.index("?>") + 2 if text.lstrip().startswith("<?xml") else 0
    end = text.rindex("</robot>")
    return text[:declaration] + "\n" + note + text[declaration:end] + _GRIPPER + "</robot>\n"


def arm_urdf_text() -> str:
    import pybullet_data

    return (Path(pybullet_data.getDataPath()) / "kuka_iiwa" / "model.urdf").read_text()


def simulator_urdf(folder: Path) -> Path:
    """A copy of the shipped URDF that PyBullet can load: mesh paths into the installed pybullet_data."""
    import pybullet_data

    meshes = str(Path(pybullet_data.getDataPath()) / "kuka_iiwa" / "meshes")
    path = folder / "iiwa_wsg50.urdf"
    path.write_text(URDF.read_text().replace(PACKAGE_MESHES, meshes))
    return path
