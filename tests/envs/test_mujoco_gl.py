"""MUJOCO_GL chooses MuJoCo's OpenGL backend: ALOHA's first frame rendered with EGL (here Mesa's software EGL, on a
GPU node the NVIDIA driver's) matches the OSMesa render, the default. Each backend renders in a process of its
own, since MuJoCo reads MUJOCO_GL once, when first imported; only MUJOCO_GL is set, as a user would set it, and
vkt_chain and vkt_envs.mujoco_rendering (either may be imported first) keep it and set PYOPENGL_PLATFORM to match."""

from __future__ import annotations

import os
import subprocess
import sys

import numpy as np
import pytest

pytestmark = pytest.mark.sim

RENDER = """
import sys
import numpy as np
from vkt_envs.aloha import make_env
env = make_env(width=160, height=120)
np.save(sys.argv[1], env.reset(0).images["top"])
env.close()
print(sorted(m for m in ("mujoco.egl", "mujoco.osmesa", "mujoco.glfw") if m in sys.modules))
"""


def chosen_only(backend: str) -> dict[str, str]:
    """This environment with MUJOCO_GL=`backend` and PYOPENGL_PLATFORM unset."""
    return {k: v for k, v in os.environ.items() if k != "PYOPENGL_PLATFORM"} | {"MUJOCO_GL": backend}


@pytest.mark.parametrize("module", ["vkt_chain", "vkt_envs.mujoco_rendering"])
def test_either_module_imported_first_keeps_egl_and_pyopengl_follows(module):
    shown = subprocess.run(
        [sys.executable, "-c", f"import os, {module}; print(os.environ['MUJOCO_GL'], os.environ['PYOPENGL_PLATFORM'])"],
        env=chosen_only("egl"),
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert shown.returncode == 0, shown.stderr[-3000:]
    assert shown.stdout.split() == ["egl", "egl"]


def render(backend: str, path) -> np.ndarray:
    done = subprocess.run(
        [sys.executable, "-c", RENDER, str(path)], env=chosen_only(backend), capture_output=True, text=True, timeout=300
    )
    assert done.returncode == 0, f"MUJOCO_GL={backend}:\n{done.stderr[-3000:]}"
    assert done.stdout.split("\n")[-2] == f"['mujoco.{backend}']", done.stdout  # that backend, and only it
    return np.load(path)


@pytest.mark.slow  # two fresh processes (about 15 s each here)
def test_egl_renders_what_osmesa_renders(tmp_path):
    osmesa = render("osmesa", tmp_path / "osmesa.npy").astype(int)
    egl = render("egl", tmp_path / "egl.npy").astype(int)
    assert egl.shape == osmesa.shape == (120, 160, 3)
    assert osmesa.std() > 10  # a scene, not a blank frame
    # Mesa renders both with the same rasteriser (identical here); a GPU's may differ at a few edge pixels
    assert np.mean(np.abs(egl - osmesa) > 8) < 0.01


def test_an_environment_left_open_at_exit_frees_its_renderer_without_a_word():
    """A MuJoCo renderer still open when the interpreter exits is freed before the modules it needs are torn down:
    no "Exception ignored" from our renderer, MuJoCo's, or its GL context's finaliser."""
    # held by a global, so it lives until the interpreter tears its modules down
    leave_open = (
        "from vkt_envs.metaworld import make_env; env = make_env(cameras=['front'], width=32, height=32); env.reset(1)"
    )
    done = subprocess.run([sys.executable, "-c", leave_open], capture_output=True, text=True, timeout=300)
    assert done.returncode == 0, done.stderr[-3000:]
    assert "Exception ignored" not in done.stderr, done.stderr[-3000:]
