"""Forward kinematics against the simulators' own link positions, and the gallery of every shipped robot."""

from __future__ import annotations

import numpy as np
import pytest
from PIL import Image
from simulated_frames import frame_errors

from vkt_chain import load_robot_spec, robot_names
from vkt_chain.draw import CURRENT
from vkt_chain.gallery import render_gallery

pytestmark = pytest.mark.sim


@pytest.mark.parametrize("name", robot_names())
def test_forward_kinematics_matches_the_simulator(name):
    spec = load_robot_spec(name)
    assert frame_errors(spec.load_model(), spec, configurations=10) <= 1e-5


def test_gallery_draws_each_robot_chain_on_its_render(tmp_path):
    written = render_gallery(tmp_path, robot_names(), n_points=100)
    assert [p.name for p in written] == [f"{n}.png" for n in robot_names()] + ["gallery.png"]
    for path in written[:-1]:
        image = np.asarray(Image.open(path))
        assert image.shape == (240, 320, 3)
        assert (image == CURRENT).all(-1).sum() >= 50  # the red chain is there
