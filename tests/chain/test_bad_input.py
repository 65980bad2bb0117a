"""Every mistake a user can make gets an error that names the thing and what was expected."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from vkt_chain import Camera, KinematicChain, RobotModel, load_robot_spec, sample_along_links


def test_missing_model_file(tmp_path):
    with pytest.raises(FileNotFoundError, match=r"robot model file not found: .*nothere\.urdf"):
        RobotModel.from_file(tmp_path / "nothere.urdf")


def test_malformed_urdf_and_mjcf(tmp_path):
    urdf = tmp_path / "broken.urdf"
    urdf.write_text("<robot name='x'><link name='a'></robot>")
    with pytest.raises(ValueError, match=r"malformed URDF .*broken\.urdf"):
        RobotModel.from_file(urdf)
    mjcf = tmp_path / "broken.xml"
    mjcf.write_text("<mujoco><worldbody><body name='a'><joint type='hinge'/></worldbody></mujoco>")
    with pytest.raises(ValueError, match=r"malformed MJCF .*broken\.xml"):
        RobotModel.from_file(mjcf)


def test_unknown_model_format(tmp_path):
    path = tmp_path / "robot.sdf"
    path.write_text("<sdf/>")
    with pytest.raises(ValueError, match=r"expected a URDF \(\.urdf\) or an MJCF"):
        RobotModel.from_file(path)


def test_unknown_frame_names_the_frame_and_suggests(two_link_urdf):
    robot = RobotModel.from_file(two_link_urdf)
    with pytest.raises(ValueError, match=r"unknown frame 'uper'; did you mean 'upper'"):
        robot.frame_positions(torch.zeros(2), ["uper"])
    with pytest.raises(ValueError, match=r"unknown frame 'elbow_link'"):
        KinematicChain(robot, (("base", "elbow_link"),))


def test_wrong_length_and_nan_joint_vectors(two_link_urdf):
    robot = RobotModel.from_file(two_link_urdf)
    with pytest.raises(ValueError, match=r"shape \(\.\.\., 2\) for joints \['shoulder', 'elbow'\], got \(3,\)"):
        robot.frame_positions(torch.zeros(3), ["tip"])
    with pytest.raises(ValueError, match="NaN or infinity"):
        robot.frame_positions(torch.tensor([0.0, float("nan")]), ["tip"])
    with pytest.raises(ValueError, match=r"no position given for joints \['elbow'\]"):
        robot.joint_vector({"shoulder": 0.0})
    with pytest.raises(ValueError, match=r"unknown joints \['knee'\]"):
        robot.joint_vector({"shoulder": 0.0, "elbow": 0.0, "knee": 1.0})


def test_non_positive_focal_length_and_bad_extrinsics():
    K = np.array([[0.0, 0, 10], [0, 100, 10], [0, 0, 1]])
    with pytest.raises(ValueError, match=r"focal lengths must be positive, got fx=0\.0"):
        Camera.from_opencv(K, np.eye(3), np.zeros(3), 20, 20, name="front")
    K[0, 0] = 100
    with pytest.raises(ValueError, match=r"camera 'front': world_to_camera\[:3, :3\] must be a rotation"):
        Camera.from_opencv(K, 2 * np.eye(3), np.zeros(3), 20, 20, name="front")
    with pytest.raises(ValueError, match="image size must be positive"):
        Camera.from_opencv(K, np.eye(3), np.zeros(3), 0, 20)
    with pytest.raises(ValueError, match=r"view_matrix must be 16 finite floats"):
        Camera.from_pybullet([1.0] * 12, [0.0] * 16, 20, 20)
    with pytest.raises(ValueError, match=r"points must have shape \(\.\.\., 3\)"):
        Camera.from_opencv(K, np.eye(3), np.zeros(3), 20, 20).project(torch.zeros(4, 2))


def test_a_non_finite_camera_entry_is_named_by_row_and_column():
    K = np.array([[100.0, 0, 10], [0, 100, np.nan], [0, 0, 1]])
    with pytest.raises(ValueError, match=r"^camera 'front': intrinsics must be finite, got nan at row 1, column 2$"):
        Camera.from_opencv(K, np.eye(3), np.zeros(3), 20, 20, name="front")
    with pytest.raises(ValueError, match=r"^camera: world_to_camera must be finite, got inf at row 0, column 3$"):
        Camera.from_opencv(np.nan_to_num(K), np.eye(3), [np.inf, 0, 0], 20, 20)
    with pytest.raises(ValueError, match=r"intrinsics must be a finite 3x3 matrix, got shape \(2, 3\)"):
        Camera(K[:2], np.eye(4), 20, 20)


def test_sampling_arguments():
    start = end = torch.zeros(2, 3)
    with pytest.raises(ValueError, match="exactly one of n_points"):
        sample_along_links(start, end, n_points=10, points_per_edge=2)
    with pytest.raises(ValueError, match="n_points must be at least 1"):
        sample_along_links(start, end, n_points=0)


def test_unknown_robot_and_malformed_spec(tmp_path):
    with pytest.raises(ValueError, match=r"unknown robot 'pandas'; did you mean 'panda'"):
        load_robot_spec("pandas")
    spec = tmp_path / "robot.yaml"
    spec.write_text("name: r\nmodel: r.urdf\nend_effector: hand\n")
    with pytest.raises(ValueError, match=r"robot\.yaml: unknown fields \['end_effector'\]"):
        load_robot_spec(spec)
    with pytest.raises(ValueError, match="unknown chain variant 'eef'"):
        load_robot_spec("panda").chain("eef")
