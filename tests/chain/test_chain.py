"""Chain derivation (forks, several arms, the end-effector variant, overrides) and keypoint chains."""

from __future__ import annotations

import pytest
import torch

from vkt_chain import (
    KeypointChain,
    RobotModel,
    derive_chain,
    end_effector_chain,
    load_robot_spec,
    robot_names,
)


def test_derived_chain_forks_at_the_gripper(two_link_urdf):
    chain = derive_chain(RobotModel.from_file(two_link_urdf))  # tips default to every leaf: tip and tool
    assert chain.edges == (("base", "upper"), ("upper", "fore"), ("fore", "tip"), ("fore", "tool"))


def test_end_effector_chain_keeps_only_the_fork(two_link_urdf):
    robot = RobotModel.from_file(two_link_urdf)
    assert end_effector_chain(robot, ["fore"], ["tip", "tool"]).edges == (("fore", "tip"), ("fore", "tool"))
    point = end_effector_chain(robot, ["tip"])
    assert point.edges == (("tip", "tip"),)
    points = point.points_3d(torch.tensor([0.0, 0.0]), n_points=5)
    assert torch.allclose(points, torch.tensor([1.5, 0.0, 0.0]).expand(5, 3))


def test_shipped_robots_derive_their_chains_from_data_entries():
    assert robot_names() == ["aloha", "kuka_iiwa", "panda", "sawyer"]
    panda = load_robot_spec("panda").chain()
    assert panda.edges[0] == ("panda_link0", "panda_link1")
    assert ("panda_leftfinger", "panda_leftfinger_tip") in panda.edges
    assert ("panda_rightfinger", "panda_rightfinger_tip") in panda.edges
    assert sum(1 for a, _ in panda.edges if a == "panda_hand") == 2  # the fork
    aloha = load_robot_spec("aloha").chain()
    assert all(a != "world" for a, _ in aloha.edges)  # two arms, no link through the table
    assert {a for a, _ in aloha.edges} >= {"vx300s_left", "vx300s_right"}
    sawyer = load_robot_spec("sawyer").chain("end_effector")
    assert sawyer.edges == (
        ("hand", "rightclaw"),
        ("rightclaw", "rightpad"),
        ("hand", "leftclaw"),
        ("leftclaw", "leftpad"),
    )


def test_explicit_edges_override_the_derived_chain(tmp_path, two_link_urdf):
    spec = tmp_path / "two_link.yaml"
    spec.write_text(f"name: two_link\nmodel: {two_link_urdf}\nedges: [[base, tip], [tip, tool]]\n")
    chain = load_robot_spec(spec).chain()
    assert chain.edges == (("base", "tip"), ("tip", "tool"))


def test_gripper_opening_moves_the_fork_points():
    spec = load_robot_spec("panda")
    chain = spec.chain("end_effector")
    q = torch.as_tensor(spec.home_posture()).repeat(2, 1)
    q[0, -2:], q[1, -2:] = 0.0, 0.04  # closed, open
    _, ends = chain.links(q)  # (2, E, 3)
    tips = [
        chain.edges.index(("panda_leftfinger", "panda_leftfinger_tip")),
        chain.edges.index(("panda_rightfinger", "panda_rightfinger_tip")),
    ]
    width = (ends[:, tips[0]] - ends[:, tips[1]]).norm(dim=-1)
    assert width[0] == pytest.approx(0.0, abs=1e-6) and width[1] == pytest.approx(0.08, abs=1e-6)
    closed, opened = chain.points_3d(q, n_points=40)
    assert (closed - opened).norm(dim=-1).max() == pytest.approx(0.04, abs=0.005)  # the fork opens


def test_keypoint_chain_samples_between_annotated_keypoints_only():
    chain = KeypointChain(edges=((0, 1), (1, 2)), n_keypoints=3)
    keypoints = torch.tensor([[10.0, 10.0], [30.0, 10.0], [30.0, 50.0]])
    points = chain.render(keypoints, width=64, height=64, n_points=7)
    assert points.pixels.shape == (7, 2) and points.visible.all()
    assert torch.allclose(points.pixels[0], keypoints[0]) and torch.allclose(points.pixels[-1], keypoints[2])
    assert torch.allclose(points.pixels[1], torch.tensor([20.0, 10.0]))  # 60 px of chain, a point every 10
    missing = chain.render(keypoints, 64, 64, keypoint_visible=torch.tensor([True, True, False]), n_points=5)
    assert torch.allclose(missing.pixels[:, 1], torch.tensor(10.0))  # all on the first, annotated link
    none = chain.render(keypoints, 64, 64, keypoint_visible=torch.tensor([False, True, False]), n_points=5)
    assert not none.visible.any()
    outside = chain.render(keypoints, width=32, height=32, n_points=7)
    assert outside.visible.tolist() == [True] * 5 + [False] * 2  # v = 40 and 50 lie below a 32 px image


def test_a_spec_inside_an_installed_package_loads_by_package_path():
    spec = load_robot_spec("vkt_chain:robots/panda.yaml")
    assert spec.model_path.is_file() and spec.chain().edges == load_robot_spec("panda").chain().edges


def test_a_joint_far_outside_its_limits_is_warned_about_once_a_call(caplog):
    """Joints at home + 1e6 drew a chain without a word: wrong units or a wrong joint order look like this."""
    spec = load_robot_spec("panda")
    robot, chain = spec.load_model(), spec.chain()
    home = torch.as_tensor(spec.home_posture())
    (lower, upper), name = robot.joint_limits[1], robot.joint_names[1]
    q = home.repeat(5, 1)
    q[:, 1] += 1e6
    q[:, 3] = torch.as_tensor(robot.joint_limits[3, 1] + 0.01)  # a little beyond: what soft limits give
    with caplog.at_level("WARNING", logger="vkt_chain.robot"):
        chain.points_3d(q, n_points=20)
        chain.points_3d(home, n_points=20)  # within the limits: no word
    assert len(caplog.records) == 1, caplog.text  # one for the joint, not one a frame
    far = f"robot 'panda': joint {name!r} at {float(home[1]) + 1e6:.6g} lies far outside its limits"
    assert f"{far} [{lower:.6g}, {upper:.6g}] (5 of 5 positions)" in caplog.text
    caplog.clear()
    with caplog.at_level("WARNING", logger="vkt_chain.robot"):
        chain.points_3d(q, n_points=20, check_limits=False)  # training's samples: checked when the chains were made
    assert not caplog.records
