"""Two cameras looking at the origin from different sides, and the pinhole projection of 3D points into them in
vkt_chain's normalised image coordinates: what the epipolar tests project chains with."""

from __future__ import annotations

import torch


def look_at(eye: torch.Tensor, target: torch.Tensor) -> torch.Tensor:
    """World-to-camera (4, 4), OpenCV axes (x right, y down, z forward)."""
    forward = (target - eye) / (target - eye).norm()
    right = torch.linalg.cross(forward, torch.tensor([0.0, 0.0, 1.0], dtype=eye.dtype))
    right = right / right.norm()
    down = torch.linalg.cross(forward, right)
    R = torch.stack([right, down, forward])
    w2c = torch.eye(4, dtype=eye.dtype)
    w2c[:3, :3], w2c[:3, 3] = R, -R @ eye
    return w2c


def two_views(size: int = 64):
    K = torch.tensor([[60.0, 0, (size - 1) / 2], [0, 60.0, (size - 1) / 2], [0, 0, 1]], dtype=torch.float64)
    origin = torch.zeros(3, dtype=torch.float64)
    eyes = [torch.tensor([2.0, 0.0, 1.0]), torch.tensor([1.4, 1.4, 1.2])]
    w2c = torch.stack([look_at(e.double(), origin) for e in eyes])
    return K.expand(2, 3, 3), w2c


def project(points: torch.Tensor, K: torch.Tensor, w2c: torch.Tensor, size: int) -> torch.Tensor:
    cam = points @ w2c[:3, :3].T + w2c[:3, 3]
    pix = cam @ K.T
    pix = pix[..., :2] / pix[..., 2:]
    return (pix + 0.5) * 2 / size - 1  # vkt_chain's normalisation
