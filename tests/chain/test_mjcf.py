"""MJCF corner cases against MuJoCo itself: off-centre hinges, several joints in one body, sites, free objects."""

from __future__ import annotations

import mujoco
import numpy as np
import pytest
import torch

from vkt_chain import RobotModel

SCENE = """
<mujoco>
  <worldbody>
    <body name="pedestal" pos="0.2 -0.1 0.3" quat="0.924 0 0 0.383">
      <body name="arm" pos="0 0 0.1" euler="0.3 0 0">
        <joint name="swing" type="hinge" axis="0 1 0" pos="0.05 0 0.02"/>
        <geom type="capsule" fromto="0 0 0 0.4 0 0" size="0.02"/>
        <body name="wrist" pos="0.4 0 0">
          <joint name="twist" type="hinge" axis="1 0 0" pos="0 0.03 0"/>
          <joint name="extend" type="slide" axis="0 0 1"/>
          <geom type="box" size="0.02 0.02 0.02"/>
          <site name="tool" pos="0 0 0.1"/>
        </body>
      </body>
    </body>
    <body name="cube" pos="0.5 0.5 0.05">
      <freejoint/>
      <geom type="box" size="0.02 0.02 0.02"/>
    </body>
  </worldbody>
</mujoco>
"""


@pytest.fixture
def scene(tmp_path):
    path = tmp_path / "scene.xml"
    path.write_text(SCENE)
    return path


def test_mjcf_frames_follow_mujoco_for_offset_hinges_and_multi_joint_bodies(scene):
    robot = RobotModel.from_file(scene)
    assert robot.joint_names == ("swing", "twist", "extend")
    assert "cube" not in robot.frame_names  # free objects are not part of the robot
    model = mujoco.MjModel.from_xml_path(str(scene))
    data = mujoco.MjData(model)
    q = np.random.default_rng(1).uniform(-1.0, 1.0, size=(20, 3))
    frames = ["pedestal", "arm", "wrist", "tool"]
    ours = robot.frame_positions(torch.from_numpy(q), frames).numpy()
    for qi, expected in zip(q, ours, strict=True):
        data.qpos[[model.joint(j).qposadr[0] for j in robot.joint_names]] = qi
        mujoco.mj_kinematics(model, data)
        simulated = [data.body(f).xpos for f in frames[:3]] + [data.site("tool").xpos]
        np.testing.assert_allclose(expected, np.stack(simulated), atol=1e-9, rtol=0)


def test_mjcf_root_below_a_moving_body_is_refused(scene):
    with pytest.raises(ValueError, match=r"a root body hangs below 'arm', which moves"):
        RobotModel.from_file(scene, root_bodies=["wrist"])
    with pytest.raises(
        ValueError, match=r"joint '' of body 'cube' is a mjJNT_FREE; a robot's joints must be hinge or slide"
    ):
        RobotModel.from_file(scene, root_bodies=["cube"])
    with pytest.raises(ValueError, match=r"unknown root body 'nope'"):
        RobotModel.from_file(scene, root_bodies=["nope"])
