"""`chain_agreement`, the one on-robot count behind chain-check and the environments' label checks, on hand-made
masks: a known share, occlusion by depth, the pixel tolerance, points outside the image."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from vkt_chain import ChainAgreement, chain_agreement
from vkt_chain.agreement import points_on_robot


def robot_block() -> np.ndarray:
    """A 10 x 8 image (W x H) whose robot is the block of columns 2-4, rows 1-5."""
    mask = np.zeros((8, 10), dtype=bool)
    mask[1:6, 2:5] = True
    return mask


def test_a_known_share_of_points_on_the_robot():
    pixels = np.array([[2, 1], [4, 5], [3.4, 2.6], [7, 3], [0, 0]])  # three in the block, two beside it
    counts = chain_agreement(pixels, robot_block(), tolerance_px=0)
    assert counts == ChainAgreement(on_robot=3, off_robot=2, occluded=0, outside=0)
    assert counts.seen == 5 and counts.fraction == pytest.approx(0.6) and counts.of_all == pytest.approx(0.6)


def test_points_round_to_the_nearest_pixel_and_clamp_into_the_image():
    pixels = np.array([[1.5, 3], [1.6, 3], [4.4, 3], [4.6, 3], [-0.4, 3], [9.5, 7.5]])
    assert points_on_robot(pixels, robot_block(), tolerance_px=0).tolist() == [True, True, True, False, False, False]


def test_the_tolerance_is_a_square_window_of_pixels():
    pixels = np.array([[1, 3], [5, 3], [6, 3], [1, 0], [5, 6], [0, 3]])  # one or two pixels from the block
    assert points_on_robot(pixels, robot_block(), tolerance_px=1).tolist() == [True, True, False, True, True, False]
    assert points_on_robot(pixels, robot_block(), tolerance_px=2).all()
    with pytest.raises(ValueError, match="tolerance_px must be a number of pixels >= 0, got -1"):
        points_on_robot(pixels, robot_block(), tolerance_px=-1)


def test_the_tolerance_grows_the_mask_as_a_max_pool_does_up_to_the_image_edge():
    """chain-check grew the mask with a max pool before the count was shared: the window gives the same points."""
    rng = np.random.default_rng(0)
    pixels = np.stack([rng.uniform(-0.5, 15.5, 400), rng.uniform(-0.5, 11.5, 400)], axis=1)
    for tolerance in (0, 1, 2):
        mask = rng.random((12, 16)) < 0.05
        pooled = torch.nn.functional.max_pool2d(
            torch.from_numpy(mask).double()[None, None], 2 * tolerance + 1, stride=1, padding=tolerance
        )
        uv = np.round(pixels).astype(int)
        expected = pooled[0, 0].numpy()[uv[:, 1].clip(0, 11), uv[:, 0].clip(0, 15)] > 0
        np.testing.assert_array_equal(points_on_robot(pixels, mask, tolerance), expected)


def test_a_point_behind_a_nearer_surface_is_occluded_not_off_the_robot():
    pixels = np.array([[3, 3], [7, 3], [8, 3], [8, 4]])
    depth = np.array([1.0, 1.0, 1.0, 1.0])  # the points' distances along the optical axis
    render = np.full((8, 10), 2.0)  # the table, behind the chain
    render[3, 8] = 0.5  # something in front of the third point
    render[4, 8] = 0.995  # a surface 5 mm in front of the fourth
    render[3, 3] = 0.5  # in front of the first too, but the robot is seen there: on the robot
    counts = chain_agreement(pixels, robot_block(), depth=depth, depth_render=render, tolerance_px=0)
    assert counts == ChainAgreement(on_robot=1, off_robot=1, occluded=2, outside=0)
    assert counts.fraction == pytest.approx(0.5) and counts.of_all == pytest.approx(0.25)
    margin = chain_agreement(pixels, robot_block(), depth=depth, depth_render=render, tolerance_px=0, depth_margin=0.01)
    assert margin == ChainAgreement(on_robot=1, off_robot=2, occluded=1, outside=0)
    assert chain_agreement(pixels, robot_block(), tolerance_px=0).occluded == 0  # no depth: nothing is occluded
    with pytest.raises(ValueError, match="both the points' depth and the depth render, or neither"):
        chain_agreement(pixels, robot_block(), depth=depth)


def test_points_outside_the_image_count_against_the_share_of_all_only():
    pixels = np.array([[3, 3], [4, 4], [7, 3], [3, 3]])
    visible = np.array([True, True, True, False])  # the last is outside the image: its pixel means nothing
    counts = chain_agreement(pixels, robot_block(), visible=visible, tolerance_px=0)
    assert counts == ChainAgreement(on_robot=2, off_robot=1, occluded=0, outside=1)
    assert counts.fraction == pytest.approx(2 / 3) and counts.of_all == pytest.approx(0.5)
    nothing = chain_agreement(pixels, robot_block(), visible=np.zeros(4, dtype=bool))
    assert nothing.seen == 0 and nothing.fraction == 1.0 and nothing.of_all == 0.0


def test_agreements_of_several_frames_pool():
    first, second = ChainAgreement(3, 1, 0, 0), ChainAgreement(5, 0, 2, 4)
    assert first + second == ChainAgreement(8, 1, 2, 4) and sum([first, second], ChainAgreement(0, 0, 0, 0)).seen == 9
