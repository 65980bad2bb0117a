"""Closing a MuJoCo scene frees its renderers' GL contexts, each in its own, and leaves other scenes rendering."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from vkt_chain import load_robot_spec
from vkt_chain.scenes import MujocoScene

pytestmark = pytest.mark.sim


@pytest.fixture(scope="module")
def spec():
    return load_robot_spec("sawyer")  # an MJCF robot: its scene renders with MuJoCo


def test_close_frees_every_gl_context_once(spec):
    scene = MujocoScene(spec)
    for width, height in ((32, 24), (48, 36)):
        scene.render(dataclasses.replace(spec.gallery, width=width, height=height))
    renderers = list(scene._renderers.values())
    assert len(renderers) == 2 and all(r._gl_context is not None for r in renderers)
    scene.close()
    assert not scene._renderers and all(r._gl_context is None and r._mjr_context is None for r in renderers)
    scene.close()  # a second close is harmless


def test_closing_one_scene_leaves_anothers_renders_intact(spec):
    # Renderer.close frees its GL objects in whichever context is current: closing `first` while `second`'s is
    # current would delete the framebuffer of `second`, whose next image would then be black
    view = dataclasses.replace(spec.gallery, width=48, height=36)
    first, second = MujocoScene(spec), MujocoScene(spec)
    try:
        first.render(view)
        before, _ = second.render(view)  # second's context is the current one
        first.close()
        after, _ = second.render(view)
        assert before.mean() > 10 and np.array_equal(before, after)
    finally:
        first.close()
        second.close()
