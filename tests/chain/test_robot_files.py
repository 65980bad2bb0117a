"""Robot files as users bring them: pybullet_data's URDFs and installed MuJoCo scenes, edited copies with what ROS
descriptions carry beyond their kinematics, and a xacro with a macro and arguments (test_chain_check.py holds the
specs' chains against their simulators' renders)."""

from __future__ import annotations

import logging
import re
from pathlib import Path

import numpy as np
import pybullet_data
import pytest
import torch
from simulated_frames import frame_errors

from helpers.robot_specs import write_spec
from vkt_chain import RobotModel, RobotSpec, load_robot_spec
from vkt_chain.spec import resolve_resource
from vkt_chain.urdf import standalone_urdf
from vkt_pipeline.cli import main

PYBULLET_DATA = Path(pybullet_data.getDataPath())
PANDA = PYBULLET_DATA / "franka_panda" / "panda.urdf"


def spec_for(folder: Path, model: Path | str, **fields) -> RobotSpec:
    return load_robot_spec(
        write_spec(folder, name=f"{Path(model).stem}-{len(list(folder.iterdir()))}", model=str(model), **fields)
    )


def warnings_of(caplog) -> list[str]:
    return [r.getMessage() for r in caplog.records if r.name == "vkt_chain.urdf" and r.levelno == logging.WARNING]


# --- real-world URDFs ---------------------------------------------------------------------------------------
@pytest.mark.sim
@pytest.mark.parametrize(
    ("file", "warned"),
    [
        ("xarm/xarm6_with_gripper.urdf", ["15 <gazebo>", "7 <transmission> (tran1, tran2, tran3, ...)"]),
        ("a1/a1.urdf", ["12 <transmission>"]),
        ("racecar/racecar.urdf", ["malformed <visual> (<visual> of link 'laser': <geometry> holds 2 shapes"]),
        ("quadruped/minitaur.urdf", []),  # <?xml version="0.0"?>, the old <joint_properties>
        ("laikago/laikago_toes.urdf", []),  # PyBullet's <contact>
        ("r2d2.urdf", []),
    ],
)
def test_pybullet_data_urdfs_load_and_follow_pybullet(file, warned, caplog, tmp_path):
    caplog.set_level(logging.WARNING)
    robot = RobotModel.from_file(PYBULLET_DATA / file)
    messages = warnings_of(caplog)
    assert len(messages) == (1 if warned else 0)
    for part in warned:
        assert part in messages[0]
    assert frame_errors(robot, spec_for(tmp_path, PYBULLET_DATA / file)) < 1e-5


# --- edited copies: what ROS descriptions carry -------------------------------------------------------------
TRANSMISSION = """
  <transmission name="panda_tran1">
    <type>transmission_interface/SimpleTransmission</type>
    <joint name="panda_joint1"><hardwareInterface>hardware_interface/PositionJointInterface</hardwareInterface></joint>
    <actuator name="panda_motor1"><mechanicalReduction>${reduction}</mechanicalReduction></actuator>
  </transmission>"""
GAZEBO = """
  <gazebo reference="panda_link1"><material>Gazebo/Grey</material></gazebo>
  <gazebo>
    <plugin filename="libgazebo_ros2_control.so" name="gazebo_ros2_control">
      <parameters>$(find franka_description)/config/controllers.yaml</parameters>
    </plugin>
  </gazebo>"""
ROS2_CONTROL = """
  <ros2_control name="FrankaHardware" type="system">
    <hardware><plugin>franka_hardware/FrankaHardwareInterface</plugin><param name="robot_ip">${ip}</param></hardware>
    <joint name="panda_joint1"><command_interface name="position"/><state_interface name="position"/></joint>
  </ros2_control>"""


def add(block: str):
    return lambda text: text.replace("</robot>", block + "\n</robot>")


def unresolvable_meshes(text: str) -> str:
    return re.sub(r'filename="[^"]*/meshes/visual/', 'filename="package://franka_description/meshes/visual/', text)


def broken_inertials(text: str) -> str:
    text = re.sub(r'<mass value="[^"]*"', '<mass value="${link_mass}"', text, count=2)  # links 0 and 1
    return re.sub(r'(<link name="panda_link2">.*?ixx=")[^"]*', r"\g<1>${ixx}", text, count=1, flags=re.S)


def without_axes(text: str) -> str:  # URDF's default axis is x (pytorch-kinematics' own default is z)
    return re.sub(r"<axis [^>]*/>", "", text)


EDITS = {
    "transmission": (add(TRANSMISSION), True, ["1 <transmission> (panda_tran1)"]),
    "gazebo": (add(GAZEBO), True, ["2 <gazebo>"]),
    "ros2_control": (add(ROS2_CONTROL), True, ["1 <ros2_control> (FrankaHardware)"]),
    "package_meshes": (unresolvable_meshes, False, ["meshes not found (package://franka_description/meshes/visual/"]),
    "inertials": (
        broken_inertials,
        True,
        [
            "3 malformed <inertial>",
            "<inertial> of link 'panda_link0': mass value='${link_mass}' is not 1 number",
            "<inertial> of link 'panda_link2': inertia ixx='${ixx}' is not 1 number",
        ],
    ),
    "all_at_once": (
        lambda text: broken_inertials(unresolvable_meshes(add(TRANSMISSION + GAZEBO + ROS2_CONTROL)(text))),
        False,
        ["1 <transmission>", "2 <gazebo>", "1 <ros2_control>", "meshes not found", "malformed <inertial>"],
    ),
    "no_axes": (without_axes, True, []),
}


@pytest.mark.sim
@pytest.mark.parametrize("edit", list(EDITS))
def test_edited_panda_loads_with_one_warning_and_follows_pybullet(edit, caplog, tmp_path):
    change, pybullet_loads_it, warned = EDITS[edit]
    original = standalone_urdf(PANDA)  # meshes named absolutely, so that the copy finds them from tmp_path
    edited = tmp_path / "panda.urdf"
    edited.write_text(change(original))
    assert edited.read_text() != original
    caplog.set_level(logging.WARNING)
    robot = RobotModel.from_file(edited)
    messages = warnings_of(caplog)
    assert len(messages) == (1 if warned else 0)
    for part in warned:
        assert part in messages[0]
    # PyBullet refuses meshes it cannot find; there the unedited file, with the same joints, is the reference
    assert frame_errors(robot, spec_for(tmp_path, edited if pybullet_loads_it else PANDA)) < 1e-5


# --- xacro --------------------------------------------------------------------------------------------------
SEGMENT_XACRO = """\
<robot xmlns:xacro="http://www.ros.org/wiki/xacro">
  <xacro:macro name="segment" params="index parent length axis">
    <link name="link${index}">
      <visual>
        <origin xyz="0 0 ${length / 2}"/><geometry><cylinder radius="0.03" length="${length}"/></geometry>
      </visual>
      <inertial><mass value="1"/><inertia ixx="0.01" ixy="0" ixz="0" iyy="0.01" iyz="0" izz="0.01"/></inertial>
    </link>
    <joint name="joint${index}" type="revolute">
      <parent link="${parent}"/><child link="link${index}"/>
      <origin xyz="0 0 ${length}" rpy="0 0 ${pi / 4}"/><axis xyz="${axis}"/>
      <limit lower="-2" upper="2" effort="${effort}" velocity="1"/>
    </joint>
  </xacro:macro>
</robot>
"""
ARM_XACRO = """\
<robot name="arm" xmlns:xacro="http://www.ros.org/wiki/xacro">
  <xacro:arg name="length" default="0.3"/>
  <xacro:arg name="with_tool" default="false"/>
  <xacro:property name="effort" value="10"/>
  <xacro:include filename="$(find my_arm)/urdf/segment.xacro"/>
  <link name="base"/>
  <xacro:segment index="1" parent="base" length="$(arg length)" axis="0 0 1"/>
  <xacro:segment index="2" parent="link1" length="$(arg length)" axis="0 1 0"/>
  <xacro:segment index="3" parent="link2" length="$(arg length)" axis="1 0 0"/>
  <xacro:if value="$(arg with_tool)">
    <link name="tool"/>
    <joint name="tool_mount" type="fixed"><parent link="link3"/><child link="tool"/><origin xyz="0 0 0.1"/></joint>
  </xacro:if>
  <transmission name="tran1">
    <type>transmission_interface/SimpleTransmission</type>
    <joint name="joint1"><hardwareInterface>EffortJointInterface</hardwareInterface></joint>
    <actuator name="motor1"><mechanicalReduction>1</mechanicalReduction></actuator>
  </transmission>
</robot>
"""


@pytest.fixture
def arm_package(tmp_path) -> Path:
    """A ROS-style package: package.xml, and a xacro that includes a macro through $(find my_arm)."""
    package = tmp_path / "src" / "my_arm"
    (package / "urdf").mkdir(parents=True)
    (package / "package.xml").write_text('<package format="3"><name>my_arm</name><version>0.1.0</version></package>')
    (package / "urdf" / "segment.xacro").write_text(SEGMENT_XACRO)
    (package / "urdf" / "arm.urdf.xacro").write_text(ARM_XACRO)
    return package


@pytest.mark.sim
def test_xacro_with_a_macro_and_arguments_follows_pybullet(arm_package, tmp_path, caplog):
    caplog.set_level(logging.WARNING)
    model = str(arm_package / "urdf" / "arm.urdf.xacro")
    spec = load_robot_spec(
        write_spec(tmp_path, name="arm", model=model, xacro_args={"length": 0.5, "with_tool": True}, tips=["tool"])
    )
    robot = spec.load_model()
    assert robot.joint_names == ("joint1", "joint2", "joint3")
    assert robot.root == "base" and "tool" in robot.frame_names  # with_tool: true took the xacro:if branch
    tool = robot.frame_positions(torch.zeros(3), ["tool"])[0].numpy()
    np.testing.assert_allclose(tool, [0.0, 0.0, 3 * 0.5 + 0.1], atol=1e-6)  # length: 0.5, not the default 0.3
    assert warnings_of(caplog) == [f"{model}: ignored what does not change the kinematics: 1 <transmission> (tran1)"]
    assert frame_errors(robot, spec) < 1e-5  # PyBullet loads the file compiled with the spec's arguments


def test_xacro_arguments_are_checked(arm_package, tmp_path):
    model = str(arm_package / "urdf" / "arm.urdf.xacro")
    misspelt = load_robot_spec(write_spec(tmp_path, name="a", model=model, xacro_args={"lenght": 0.5}))
    with pytest.raises(ValueError, match=r"xacro_args \['lenght'\] are not arguments of the file; it has \['length'"):
        misspelt.load_model()
    with pytest.raises(ValueError, match=r"unknown fields \['xacro_arg'\]"):
        load_robot_spec(write_spec(tmp_path, name="b", model=model, xacro_arg={"length": 0.5}))
    with pytest.raises(ValueError, match=r"xacro_args 'length' must be a string, a number or a boolean, got list"):
        load_robot_spec(write_spec(tmp_path, name="c", model=model, xacro_args={"length": [0.5]}))
    with pytest.raises(ValueError, match=r"xacro_args apply to \.xacro files only"):
        RobotModel.from_file(PANDA, xacro_args={"length": "0.5"})
    (arm_package / "urdf" / "segment.xacro").write_text(SEGMENT_XACRO.replace("${effort}", "${max_effort}"))
    with pytest.raises(ValueError, match=r"xacro .*arm\.urdf\.xacro: name 'max_effort' is not defined"):
        RobotModel.from_file(model)


# A vendor's description as franka_ros writes one (fr3.urdf.xacro with gazebo:=true): a Gazebo block and three
# transmissions per joint make the compiled file some 12,700 characters. PyBullet reads a URDF in lines of at most
# 8,191 characters and joins them with line breaks, so one long line is cut, here inside a tag's name.
VENDOR_XACRO = """\
<robot name="vendor_arm" xmlns:xacro="http://www.ros.org/wiki/xacro">
  <xacro:macro name="joint_blocks" params="index">
    <gazebo reference="vendor_arm_joint${index}"><provideFeedback>true</provideFeedback></gazebo>
    <xacro:macro name="transmission" params="interface">
      <transmission name="vendor_arm_joint${index}_${interface}">
        <type>transmission_interface/SimpleTransmission</type>
        <joint name="vendor_arm_joint${index}">
          <hardwareInterface>hardware_interface/${interface}</hardwareInterface>
        </joint>
        <actuator name="vendor_arm_motor${index}">
          <hardwareInterface>hardware_interface/${interface}</hardwareInterface>
        </actuator>
      </transmission>
    </xacro:macro>
    <xacro:transmission interface="PositionJointInterface"/>
    <xacro:transmission interface="VelocityJointInterface"/>
    <xacro:transmission interface="EffortJointInterface"/>
  </xacro:macro>
  <xacro:macro name="segment" params="index parent">
    <link name="vendor_arm_link${index}">
      <visual><origin xyz="0 0 0.06"/><geometry><cylinder radius="0.05" length="0.12"/></geometry></visual>
      <inertial><mass value="1"/><inertia ixx="0.01" ixy="0" ixz="0" iyy="0.01" iyz="0" izz="0.01"/></inertial>
    </link>
    <joint name="vendor_arm_joint${index}" type="revolute">
      <parent link="${parent}"/><child link="vendor_arm_link${index}"/>
      <origin xyz="0 0 0.12"/><axis xyz="0 ${index % 2} ${1 - index % 2}"/>
      <limit lower="-2.8973" upper="2.8973" effort="87.0" velocity="2.175"/>
      <dynamics D="1" K="7000" damping="0.003" friction="0.0" mu_coulomb="0" mu_viscous="16"/>
    </joint>
    <xacro:joint_blocks index="${index}"/>
  </xacro:macro>
  <link name="vendor_arm_link0">
    <visual><origin xyz="0 0 0.06"/><geometry><cylinder radius="0.05" length="0.12"/></geometry></visual>
  </link>
  <xacro:segment index="1" parent="vendor_arm_link0"/>
  <xacro:segment index="2" parent="vendor_arm_link1"/>
  <xacro:segment index="3" parent="vendor_arm_link2"/>
  <xacro:segment index="4" parent="vendor_arm_link3"/>
  <xacro:segment index="5" parent="vendor_arm_link4"/>
  <xacro:segment index="6" parent="vendor_arm_link5"/>
  <xacro:segment index="7" parent="vendor_arm_link6"/>
</robot>
"""


@pytest.mark.sim
def test_a_vendors_long_xacro_compiles_to_a_urdf_pybullet_reads(tmp_path, capsys, caplog):
    model = tmp_path / "vendor_arm.urdf.xacro"
    model.write_text(VENDOR_XACRO)
    spec = write_spec(tmp_path, name="vendor_arm", model=str(model))
    picture = tmp_path / "check.png"
    main(["chain-check", str(spec), "--out", str(picture)])
    assert float(re.match(r"gallery: (\d\.\d+);", capsys.readouterr().out)[1]) > 0.9
    assert frame_errors(load_robot_spec(spec).load_model(), load_robot_spec(spec)) < 1e-5
    compiled = standalone_urdf(model)
    assert len(compiled) > 8191 and max(map(len, compiled.splitlines())) < 8191
    one_line = tmp_path / "one_line.urdf"  # as some exporters write a URDF: ours reads it, PyBullet cannot
    one_line.write_text(re.sub(r">\s+<", "><", compiled))
    with pytest.raises(SystemExit) as stop:
        main(["chain-check", str(write_spec(tmp_path, name="one_line", model=str(one_line))), "--out", str(picture)])
    assert stop.value.code == 2
    assert f"vkt chain-check: PyBullet cannot load {one_line}: a line of {len(one_line.read_text())} characters" in (
        caplog.text
    )


# --- what kinematics needs stays an error -------------------------------------------------------------------
BROKEN = {
    "missing parent link": (
        lambda t: t.replace('<parent link="upper"/>', '<parent link="uper"/>'),
        r"joint 'elbow': parent link 'uper' is not a link of it",
    ),
    "bad joint type": (
        lambda t: t.replace('name="elbow" type="revolute"', 'name="elbow" type="revolving"'),
        r"joint 'elbow' is of type 'revolving'; expected one of revolute, continuous, prismatic, fixed",
    ),
    "bad origin numbers": (
        lambda t: t.replace('<origin xyz="1 0 0"/>', '<origin xyz="1 ${y} 0"/>'),
        r"joint 'elbow': origin xyz '1 \$\{y\} 0' must be 3 finite numbers \(an unexpanded xacro expression",
    ),
    "cycle": (
        lambda t: t.replace('<parent link="base"/><child link="upper"/>', '<parent link="tip"/><child link="upper"/>'),
        r"the joints between links \['upper', 'fore', 'tip', 'tool'\] form a cycle",
    ),
    "two parents": (
        lambda t: t.replace('<parent link="fore"/><child link="tool"/>', '<parent link="fore"/><child link="tip"/>'),
        r"link 'tip' is the child of two joints, 'wrist' and 'tool_mount'",
    ),
    "two roots": (
        lambda t: t.replace('<link name="tool"/>', '<link name="tool"/><link name="stray"/>'),
        r"several root links \['base', 'stray'\]",
    ),
}


@pytest.mark.parametrize("fault", list(BROKEN))
def test_kinematically_broken_urdf_raises_a_clear_error(fault, two_link_urdf):
    change, message = BROKEN[fault]
    broken = change(two_link_urdf.read_text())
    assert broken != two_link_urdf.read_text()
    two_link_urdf.write_text(broken)
    with pytest.raises(ValueError, match=r"malformed URDF .*two_link\.urdf: (" + message + ")"):
        RobotModel.from_file(two_link_urdf)


def test_husky_urdf_with_an_unexpanded_xacro_origin_raises_a_clear_error():
    with pytest.raises(
        ValueError, match=r"joint 'imu_joint': origin xyz '\$\(optenv HUSKY_IMU_XYZ .*\(an unexpanded xacro expression"
    ):
        RobotModel.from_file(PYBULLET_DATA / "husky" / "husky.urdf")


# --- MJCF ---------------------------------------------------------------------------------------------------
@pytest.mark.sim
@pytest.mark.parametrize(
    ("model", "root_bodies"),
    [
        ("gym_aloha:assets/bimanual_viperx_insertion.xml", ["vx300s_left", "vx300s_right"]),  # includes, two arms
        ("metaworld:assets/sawyer_xyz/sawyer_pick_place_v3.xml", ["base"]),
        ("dm_control:suite/manipulator.xml", ["upper_arm"]),  # its objects' sites share their bodies' names
        ("dm_control:suite/reacher.xml", None),
    ],
)
def test_installed_mujoco_models_follow_mujoco(model, root_bodies, tmp_path):
    fields = {"name": "robot", "model": model} | ({"root_bodies": root_bodies} if root_bodies else {})
    spec = load_robot_spec(write_spec(tmp_path, **fields))
    assert frame_errors(spec.load_model(), spec) <= 1e-9


def test_mjcf_frames_named_twice_are_refused():
    manipulator = resolve_resource("dm_control:suite/manipulator.xml", Path.cwd())
    with pytest.raises(ValueError, match=r"a body and a site share the names \['ball', 'cup', 'peg'"):
        RobotModel.from_file(manipulator)  # the default roots take in its objects
