"""Pinhole cameras and the projection of 3D points into their images.

One convention everywhere (OpenCV's): the camera looks along +z, x points right and y down in the image; a
pixel coordinate (u, v) counts columns and rows from the top-left, and the centre of pixel (i, j) lies at
(u, v) = (i, j), so the image spans [-0.5, W - 0.5] x [-0.5, H - 0.5]. Constructors convert MuJoCo's and
PyBullet's (OpenGL: looking along -z, y up) conventions into this one.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import torch

# OpenGL eye coordinates (x right, y up, looking along -z) -> OpenCV camera coordinates (x right, y down, +z).
_GL_TO_CV = np.diag([1.0, -1.0, -1.0])


@dataclass(frozen=True)
class Projection:
    """Pixels of a batch of points, with their depth and where they fall."""

    pixels: torch.Tensor  # (..., 2) u, v in pixels
    depth: torch.Tensor  # (...,) distance along the optical axis, metres
    behind: torch.Tensor  # (...,) bool, depth <= near plane: the pixel is meaningless
    outside: torch.Tensor  # (...,) bool, in front of the camera but outside the image

    @property
    def visible(self) -> torch.Tensor:
        return ~(self.behind | self.outside)


def _finite_matrix(matrix: np.ndarray, size: int, what: str) -> None:
    """`matrix` is size x size and finite, or an error naming the first entry that is not (row, column)."""
    if matrix.shape != (size, size):
        raise ValueError(f"{what} must be a finite {size}x{size} matrix, got shape {matrix.shape}")
    bad = np.argwhere(~np.isfinite(matrix))
    if len(bad):
        row, col = bad[0]
        raise ValueError(f"{what} must be finite, got {matrix[row, col]} at row {row}, column {col}")


@dataclass(frozen=True, eq=False)
class Camera:
    """Intrinsics K (3x3), world-to-camera extrinsics (4x4, OpenCV axes) and image size in pixels."""

    intrinsics: np.ndarray
    world_to_camera: np.ndarray
    width: int
    height: int
    name: str = ""

    def __post_init__(self) -> None:
        K = np.asarray(self.intrinsics, dtype=np.float64)
        E = np.asarray(self.world_to_camera, dtype=np.float64)
        label = f"camera {self.name!r}" if self.name else "camera"
        _finite_matrix(K, 3, f"{label}: intrinsics")
        if K[0, 0] <= 0 or K[1, 1] <= 0:
            raise ValueError(f"{label}: focal lengths must be positive, got fx={K[0, 0]}, fy={K[1, 1]}")
        _finite_matrix(E, 4, f"{label}: world_to_camera")
        R = E[:3, :3]
        if not np.allclose(R @ R.T, np.eye(3), atol=1e-5) or np.linalg.det(R) < 0:
            raise ValueError(f"{label}: world_to_camera[:3, :3] must be a rotation matrix")
        if int(self.width) <= 0 or int(self.height) <= 0:
            raise ValueError(f"{label}: image size must be positive, got {self.width}x{self.height}")
        object.__setattr__(self, "intrinsics", K)
        object.__setattr__(self, "world_to_camera", E)
        object.__setattr__(self, "width", int(self.width))
        object.__setattr__(self, "height", int(self.height))

    # --- constructors -------------------------------------------------------------------------------------
    @classmethod
    def from_opencv(cls, K, R, t, width: int, height: int, name: str = "") -> Camera:
        """OpenCV calibration: x_cam = R @ x_world + t, pixels = K @ x_cam (divided by depth)."""
        E = np.eye(4)
        E[:3, :3] = np.asarray(R, dtype=np.float64)
        E[:3, 3] = np.asarray(t, dtype=np.float64).reshape(3)
        return cls(np.asarray(K, dtype=np.float64), E, width, height, name)

    @classmethod
    def from_mujoco(cls, model, data, camera: str | int, width: int, height: int) -> Camera:
        """A MuJoCo camera as currently placed in `data` (after mj_forward): fovy, cam_xpos, cam_xmat."""
        try:
            cam = model.camera(camera)
        except (KeyError, IndexError, ValueError) as err:
            names = [model.camera(i).name for i in range(model.ncam)]
            raise ValueError(f"unknown MuJoCo camera {camera!r}; the model has {names}") from err
        if np.any(np.asarray(model.cam_sensorsize[cam.id]) > 0):
            raise ValueError(
                f"MuJoCo camera {cam.name!r} sets sensorsize/focal intrinsics; only fovy cameras are supported"
            )
        fy = 0.5 * height / math.tan(math.radians(float(model.cam_fovy[cam.id])) / 2)
        K = np.array([[fy, 0.0, (width - 1) / 2], [0.0, fy, (height - 1) / 2], [0.0, 0.0, 1.0]])
        camera_to_world = np.asarray(data.cam_xmat[cam.id], dtype=np.float64).reshape(3, 3)  # columns: GL axes
        R = _GL_TO_CV @ camera_to_world.T
        t = -R @ np.asarray(data.cam_xpos[cam.id], dtype=np.float64)
        return cls.from_opencv(K, R, t, width, height, name=cam.name)

    @classmethod
    def from_pybullet(
        cls,
        view_matrix,
        projection_matrix,
        width: int,
        height: int,
        name: str = "",
        tiny_renderer: bool = False,
    ) -> Camera:
        """PyBullet's 16-float view and projection matrices, column-major as computeViewMatrix returns them.

        `tiny_renderer`: the image comes from ER_TINY_RENDERER, which samples pixel (i, j) at viewport point
        (i, j) rather than at its centre as OpenGL does; its images sit (+0.5, -0.5) px from OpenGL's."""
        V = _column_major(view_matrix, "view_matrix")
        P = _column_major(projection_matrix, "projection_matrix")
        if not (np.isclose(P[3, 2], -1.0) and np.allclose(P[3, [0, 1, 3]], 0.0) and np.isclose(P[0, 1], 0.0)):
            raise ValueError("projection_matrix must be an OpenGL perspective matrix (last row 0, 0, -1, 0)")
        # ndc_x = P00 x/z - P02 and ndc_y = -P11 y/z - P12 in OpenCV camera axes; pixels from ndc.
        fx, fy = P[0, 0] * width / 2, P[1, 1] * height / 2
        cx, cy = (1 - P[0, 2]) * width / 2 - 0.5, (1 + P[1, 2]) * height / 2 - 0.5
        if tiny_renderer:
            cx, cy = cx + 0.5, cy - 0.5
        K = np.array([[fx, 0.0, cx], [0.0, fy, cy], [0.0, 0.0, 1.0]])
        E = np.eye(4)
        E[:3, :] = _GL_TO_CV @ V[:3, :]
        return cls(K, E, width, height, name)

    # --- projection ---------------------------------------------------------------------------------------
    def project(self, points: torch.Tensor, near: float = 1e-6) -> Projection:
        """Pixels of `points` (..., 3) in world coordinates; differentiable in the points."""
        if points.shape[-1:] != (3,):
            raise ValueError(f"points must have shape (..., 3), got {tuple(points.shape)}")
        E = torch.as_tensor(self.world_to_camera, dtype=points.dtype, device=points.device)
        K = torch.as_tensor(self.intrinsics, dtype=points.dtype, device=points.device)
        p_cam = points @ E[:3, :3].T + E[:3, 3]  # (..., 3)
        depth = p_cam[..., 2]
        behind = depth <= near
        z = torch.where(behind, torch.ones_like(depth), depth)
        uvw = p_cam @ K.T
        pixels = uvw[..., :2] / z.unsqueeze(-1)
        u, v = pixels.unbind(-1)
        outside = ~behind & ((u < -0.5) | (u > self.width - 0.5) | (v < -0.5) | (v > self.height - 0.5))
        return Projection(pixels, depth, behind, outside)

    @property
    def position(self) -> np.ndarray:
        """The optical centre in world coordinates."""
        R, t = self.world_to_camera[:3, :3], self.world_to_camera[:3, 3]
        return -R.T @ t


def _column_major(matrix, what: str) -> np.ndarray:
    flat = np.asarray(matrix, dtype=np.float64).reshape(-1)
    if flat.size != 16 or not np.all(np.isfinite(flat)):
        raise ValueError(f"{what} must be 16 finite floats (column-major 4x4), got {flat.size} values")
    return flat.reshape(4, 4).T
