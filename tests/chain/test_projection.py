"""Exact projections and point sets on the planar two-link arm, seen by a camera 4 m above it."""

from __future__ import annotations

import math

import numpy as np
import pytest
import torch

from vkt_chain import Camera, PointSet, RobotModel, derive_chain, render_chain, sample_along_links

F, CX, CY, W, H, HEIGHT = 100.0, 159.5, 119.5, 320, 240, 4.0


def overhead_camera() -> Camera:
    """Looks straight down at the origin from z = 4 m: world x -> image u, world y -> image -v."""
    R = np.array([[1.0, 0.0, 0.0], [0.0, -1.0, 0.0], [0.0, 0.0, -1.0]])  # camera axes in world
    t = -R @ np.array([0.0, 0.0, HEIGHT])
    K = np.array([[F, 0, CX], [0, F, CY], [0, 0, 1]])
    return Camera.from_opencv(K, R, t, W, H)


def expected_pixel(x: float, y: float) -> tuple[float, float]:
    return CX + F * x / HEIGHT, CY - F * y / HEIGHT


def test_planar_two_link_arm_projects_to_the_exact_pixels(two_link_urdf):
    robot = RobotModel.from_file(two_link_urdf)
    shoulder, elbow = 0.7, -1.1
    q = torch.tensor([shoulder, elbow], dtype=torch.float64)
    frames = ["base", "fore", "tip"]
    points = robot.frame_positions(q, frames)
    pixels = overhead_camera().project(points).pixels
    elbow_xy = (math.cos(shoulder), math.sin(shoulder))
    tip_xy = (elbow_xy[0] + 0.5 * math.cos(shoulder + elbow), elbow_xy[1] + 0.5 * math.sin(shoulder + elbow))
    expected = torch.tensor([expected_pixel(0, 0), expected_pixel(*elbow_xy), expected_pixel(*tip_xy)])
    assert torch.allclose(pixels, expected.to(pixels.dtype), atol=1e-4, rtol=0)


def test_uniform_arc_length_sampling_spaces_points_equally_along_the_whole_chain(two_link_urdf):
    robot = RobotModel.from_file(two_link_urdf)
    chain = derive_chain(robot, tips=["tip"])
    assert chain.edges == (("base", "upper"), ("upper", "fore"), ("fore", "tip"))
    q = torch.tensor([0.0, math.pi / 2], dtype=torch.float64)  # upper along x, fore along y
    points = chain.points_3d(q, n_points=16)  # total length 1.5 m -> a point every 0.1 m
    arc = torch.cat([points[:11, 0], 1 + points[11:, 1]])  # distance from the base along the chain
    assert torch.allclose(arc, torch.linspace(0, 1.5, 16, dtype=torch.float64), atol=1e-12)
    # projection keeps the order and lands on the straight pixel segments
    pixels = render_chain(chain, q, overhead_camera(), n_points=16).pixels
    assert torch.allclose(pixels[10], torch.tensor(expected_pixel(1.0, 0.0), dtype=torch.float64), atol=1e-4)


def test_release_rule_puts_a_fixed_count_on_every_edge_whatever_its_length():
    start = torch.tensor([[0.0, 0.0], [0.0, 0.0]])
    end = torch.tensor([[10.0, 0.0], [0.0, 1.0]])  # a long edge and a short one
    points = sample_along_links(start, end, n_points=None, points_per_edge=5)
    assert points.shape == (10, 2)
    assert torch.allclose(points[:5, 0], torch.tensor([0.0, 2.5, 5.0, 7.5, 10.0]))
    assert torch.allclose(points[5:, 1], torch.tensor([0.0, 0.25, 0.5, 0.75, 1.0]))
    uniform = sample_along_links(start, end, n_points=12)
    assert (uniform[:, 1] > 0).sum() == 1  # the short edge gets its share by length: one point of 12


def test_sampling_is_batched_deterministic_and_differentiable(two_link_urdf):
    chain = derive_chain(RobotModel.from_file(two_link_urdf))
    q = torch.randn(4, 3, 2, dtype=torch.float64, requires_grad=True)
    cameras = [overhead_camera(), overhead_camera()]
    first = render_chain(chain, q, cameras, n_points=50)
    second = render_chain(chain, q, cameras, n_points=50)
    assert first.pixels.shape == (4, 3, 2, 50, 2) and first.visible.shape == (4, 3, 2, 50)
    assert torch.equal(first.pixels, second.pixels)
    first.pixels.sum().backward()
    assert q.grad is not None and torch.isfinite(q.grad).all() and q.grad.abs().sum() > 0
    single = render_chain(chain, q[1, 2], cameras[0], n_points=50).pixels
    assert torch.allclose(single, first.pixels[1, 2, 0])


def test_float32_and_float64_agree(two_link_urdf):
    robot = RobotModel.from_file(two_link_urdf)
    q = torch.tensor([[0.3, -0.4], [1.2, 2.0]], dtype=torch.float64)
    p64 = robot.frame_positions(q, ["tip", "tool"])
    p32 = robot.frame_positions(q.float(), ["tip", "tool"])
    assert p32.dtype == torch.float32 and p64.dtype == torch.float64
    assert torch.allclose(p32.double(), p64, atol=1e-6)


def test_visibility_flags_points_behind_the_camera_and_outside_the_image():
    camera = overhead_camera()
    points = torch.tensor([[0.0, 0.0, 0.0], [0.0, 0.0, 5.0], [20.0, 0.0, 0.0], [0.5, 0.5, 0.0]])
    projection = camera.project(points)
    assert projection.behind.tolist() == [False, True, False, False]
    assert projection.outside.tolist() == [False, False, True, False]
    assert projection.visible.tolist() == [True, False, False, True]
    assert torch.allclose(projection.depth, torch.tensor([4.0, -1.0, 4.0, 4.0]))


def test_normalised_coordinates_span_the_image_edges_and_round_trip():
    pixels = torch.tensor([[-0.5, -0.5], [W - 0.5, H - 0.5], [CX, CY]])
    point_set = PointSet(pixels, torch.ones(3, dtype=torch.bool), W, H)
    normalised = point_set.normalised()
    assert torch.allclose(normalised, torch.tensor([[-1.0, -1.0], [1.0, 1.0], [0.0, 0.0]]))
    back = PointSet.from_normalised(normalised, W, H)
    assert torch.allclose(back.pixels, pixels) and back.visible.all()
    outside = PointSet.from_normalised(torch.tensor([[1.2, 0.0]]), W, H)
    assert not outside.visible.any()


def test_pybullet_and_opencv_constructors_agree_on_the_same_camera():
    """A PyBullet camera built from known GL matrices equals the OpenCV camera they describe."""
    fovy, near, far = 60.0, 0.1, 10.0
    aspect = W / H
    f = 1 / math.tan(math.radians(fovy) / 2)
    projection = np.array(
        [[f / aspect, 0, 0, 0], [0, f, 0, 0], [0, 0, (far + near) / (near - far), 2 * far * near / (near - far)],
         [0, 0, -1, 0]]
    )  # fmt: skip
    view = np.eye(4)
    view[:3, 3] = [0.1, -0.2, -3.0]  # the world origin 3 m in front of the camera
    camera = Camera.from_pybullet(view.T.reshape(-1), projection.T.reshape(-1), W, H)
    fy = f * H / 2
    assert np.allclose(camera.intrinsics, [[fy, 0, (W - 1) / 2], [0, fy, (H - 1) / 2], [0, 0, 1]])
    u, v = camera.project(torch.tensor([[0.0, 0.0, 0.0]], dtype=torch.float64)).pixels[0].tolist()
    assert u == pytest.approx((W - 1) / 2 + fy * 0.1 / 3.0) and v == pytest.approx((H - 1) / 2 + fy * 0.2 / 3.0)
