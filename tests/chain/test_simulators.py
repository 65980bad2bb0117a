"""Forward kinematics against the simulators' own link positions, and the gallery of every shipped robot."""

from __future__ import annotations

import numpy as np
import pytest
import torch
from PIL import Image

from vkt_chain import load_robot_spec, robot_names
from vkt_chain.draw import CURRENT
from vkt_chain.gallery import render_gallery
from vkt_chain.scenes import open_scene

pytestmark = pytest.mark.sim


@pytest.mark.parametrize("name", robot_names())
def test_forward_kinematics_matches_the_simulator(name):
    spec = load_robot_spec(name)
    robot = spec.load_model()
    scene = open_scene(spec)
    try:
        assert len(scene.simulator_frames) >= len(robot.joint_names)  # every moving link is compared
        rng = np.random.default_rng(0)
        low, high = robot.joint_limits.T
        configurations = rng.uniform(low, high, size=(10, len(robot.joint_names)))
        ours = robot.frame_positions(torch.from_numpy(configurations), scene.simulator_frames).numpy()
        for q, expected in zip(configurations, ours, strict=True):
            scene.set_joint_positions(q)
            simulated = np.stack([scene.frame_position(f) for f in scene.simulator_frames])
            np.testing.assert_allclose(expected, simulated, atol=1e-5, rtol=0)
    finally:
        scene.close()


def test_gallery_draws_each_robot_chain_on_its_render(tmp_path):
    written = render_gallery(tmp_path, robot_names(), n_points=100)
    assert [p.name for p in written] == [f"{n}.png" for n in robot_names()] + ["gallery.png"]
    for path in written[:-1]:
        image = np.asarray(Image.open(path))
        assert image.shape == (240, 320, 3)
        assert (image == CURRENT).all(-1).sum() >= 50  # the red chain is there
