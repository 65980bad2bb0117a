"""Camera conventions checked against real renders.

Small spheres are rendered by MuJoCo (segmentation) and PyBullet (ER_TINY_RENDERER, segmentation mask) into
non-square images; the projection of each sphere's centre must land on the mean (col, row) of its pixels.
"""

import os

os.environ.setdefault("MUJOCO_GL", "osmesa")
os.environ.setdefault("PYOPENGL_PLATFORM", os.environ["MUJOCO_GL"])

import numpy as np
import pytest
import torch

from vkt_chain.camera import Camera

WIDTH, HEIGHT = 200, 120
RADIUS = 0.01
TOLERANCE_PX = 1.5  # the bound; renders that match our pixel convention are held to 0.5 px
# Off-centre sphere centres (world, metres) around the origin, all in view of both cameras and unoccluded.
SPHERES = np.array(
    [
        [0.07, 0.00, -0.05],
        [0.12, 0.05, 0.03],
        [-0.10, 0.08, -0.04],
        [0.05, -0.12, 0.10],
        [-0.08, -0.06, 0.12],
    ]
)
COLOURS = [(1, 0, 0, 1), (0, 1, 0, 1), (0, 0, 1, 1), (1, 1, 0, 1), (1, 0, 1, 1)]


def centroid(mask: np.ndarray) -> np.ndarray:
    """Mean (col, row) of the pixels where `mask` is set: OpenCV pixel coordinates of the blob's centre."""
    rows, cols = np.nonzero(mask)
    assert rows.size > 0, "sphere not rendered"
    return np.array([cols.mean(), rows.mean()])


def project(camera: Camera, points: np.ndarray):
    return camera.project(torch.as_tensor(points, dtype=torch.float64))


def assert_on_centroids(camera: Camera, centroids: np.ndarray, tolerance: float = TOLERANCE_PX) -> None:
    proj = project(camera, SPHERES)
    assert bool(proj.visible.all())
    errors = np.linalg.norm(proj.pixels.numpy() - centroids, axis=-1)
    assert errors.max() < tolerance, f"pixel errors {errors}"


def assert_behind_and_outside(camera: Camera) -> None:
    """A point behind the optical centre is `behind`; one far to the side, yet in front, is `outside`."""
    R = camera.world_to_camera[:3, :3]
    forward, right = R[2], R[0]  # OpenCV camera axes in world coordinates
    behind_point = camera.position - 0.5 * forward
    outside_point = camera.position + 0.5 * forward + 5.0 * right
    proj = project(camera, np.stack([behind_point, outside_point, SPHERES[0]]))
    assert proj.behind.tolist() == [True, False, False]
    assert proj.outside.tolist() == [False, True, False]
    assert proj.pixels[1, 0] > WIDTH


# --- MuJoCo -------------------------------------------------------------------------------------------------
def _look_at_xyaxes(eye, target, up=(0.0, 0.0, 1.0)) -> str:
    back = np.subtract(eye, target) / np.linalg.norm(np.subtract(eye, target))  # MuJoCo camera looks along -z
    x = np.cross(up, back)
    x /= np.linalg.norm(x)
    y = np.cross(back, x)
    return " ".join(f"{c:.6f}" for c in (*x, *y))


def _mjcf() -> str:
    eye, target = (0.35, -0.45, 0.30), (0.02, -0.01, 0.03)
    geoms = "\n".join(
        f'<geom name="s{i}" type="sphere" size="{RADIUS}" pos="{x} {y} {z}" rgba="{" ".join(map(str, c))}"/>'
        for i, ((x, y, z), c) in enumerate(zip(SPHERES, COLOURS, strict=True))
    )
    return f"""
    <mujoco>
      <worldbody>
        <light pos="0 0 2"/>
        <camera name="cam" pos="{" ".join(map(str, eye))}" xyaxes="{_look_at_xyaxes(eye, target)}"
                fovy="26"/>
        {geoms}
      </worldbody>
    </mujoco>"""


@pytest.mark.sim
def test_mujoco_projection_matches_segmentation_render():
    mujoco = pytest.importorskip("mujoco")
    model = mujoco.MjModel.from_xml_string(_mjcf())
    model.vis.quality.shadowsize = 0
    data = mujoco.MjData(model)
    mujoco.mj_forward(model, data)
    with mujoco.Renderer(model, height=HEIGHT, width=WIDTH) as renderer:
        renderer.enable_segmentation_rendering()
        renderer.update_scene(data, camera="cam")
        seg = renderer.render()
    assert seg.shape == (HEIGHT, WIDTH, 2)
    geom_ids = np.where(seg[..., 1] == mujoco.mjtObj.mjOBJ_GEOM, seg[..., 0], -1)
    ids = [mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_GEOM, f"s{i}") for i in range(len(SPHERES))]
    centroids = np.stack([centroid(geom_ids == i) for i in ids])

    camera = Camera.from_mujoco(model, data, "cam", WIDTH, HEIGHT)
    assert_on_centroids(camera, centroids, tolerance=0.5)
    assert_behind_and_outside(camera)


# --- PyBullet -----------------------------------------------------------------------------------------------
@pytest.fixture
def bullet():
    p = pytest.importorskip("pybullet")
    client = p.connect(p.DIRECT)
    yield p, client
    p.disconnect(client)


@pytest.mark.sim
def test_pybullet_projection_matches_segmentation_mask(bullet):
    p, client = bullet
    body_ids = []
    for position, colour in zip(SPHERES, COLOURS, strict=True):
        shape = p.createVisualShape(p.GEOM_SPHERE, radius=RADIUS, rgbaColor=colour, physicsClientId=client)
        body_ids.append(
            p.createMultiBody(
                baseMass=0, baseVisualShapeIndex=shape, basePosition=position.tolist(), physicsClientId=client
            )
        )
    view = p.computeViewMatrix([-0.30, -0.40, 0.35], [0.01, 0.02, 0.02], [0, 0, 1], physicsClientId=client)
    proj = p.computeProjectionMatrixFOV(30, WIDTH / HEIGHT, 0.05, 5.0, physicsClientId=client)
    _, _, _, _, seg = p.getCameraImage(WIDTH, HEIGHT, view, proj, renderer=p.ER_TINY_RENDERER, physicsClientId=client)
    seg = np.asarray(seg).reshape(HEIGHT, WIDTH)
    centroids = np.stack([centroid(seg == body) for body in body_ids])
    # TinyRenderer samples pixel (i, j) at viewport point (i, j), not (i + 0.5, j + 0.5) as OpenGL, so its
    # centroids sit about (+0.5, -0.5) px from the OpenGL-convention projection; tiny_renderer corrects it.
    opengl = Camera.from_pybullet(view, proj, WIDTH, HEIGHT)
    assert_on_centroids(opengl, centroids)
    camera = Camera.from_pybullet(view, proj, WIDTH, HEIGHT, tiny_renderer=True)
    assert_on_centroids(camera, centroids, tolerance=0.5)
    assert_behind_and_outside(camera)


# --- OpenCV -------------------------------------------------------------------------------------------------
def test_opencv_projection_matches_hand_computation():
    K = np.array([[500.0, 0.0, 319.5], [0.0, 400.0, 239.5], [0.0, 0.0, 1.0]])
    c, s = np.cos(0.3), np.sin(0.3)
    R = np.array([[c, 0.0, s], [0.0, 1.0, 0.0], [-s, 0.0, c]])  # rotation by 0.3 rad about y
    t = np.array([0.1, -0.2, 2.0])
    camera = Camera.from_opencv(K, R, t, 640, 480)
    points = np.array([[0.0, 0.0, 0.0], [0.3, 0.1, -0.5], [-0.4, 0.25, 1.0]])

    expected = []
    for X in points:
        xc = R @ X + t
        expected.append([500.0 * xc[0] / xc[2] + 319.5, 400.0 * xc[1] / xc[2] + 239.5, xc[2]])
    expected = np.array(expected)
    # first point by hand: x_cam = t, so u = 500 * 0.1 / 2 + 319.5, v = 400 * -0.2 / 2 + 239.5
    np.testing.assert_allclose(expected[0], [344.5, 199.5, 2.0], rtol=0, atol=1e-12)

    result = project(camera, points)
    np.testing.assert_allclose(result.pixels.numpy(), expected[:, :2], rtol=0, atol=1e-9)
    np.testing.assert_allclose(result.depth.numpy(), expected[:, 2], rtol=0, atol=1e-9)
    assert not bool(result.behind.any()) and not bool(result.outside.any())
