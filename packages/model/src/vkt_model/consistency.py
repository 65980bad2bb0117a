"""An optional multi-view consistency term: the epipolar distance between the point sets two views predict.

The paper says the future point sets of different views are trained to be consistent with each other; the authors'
release has no such term and relies on the cross-view attention. This term is for samples whose cameras are known
(`Batch.intrinsics`, `Batch.world_to_camera`): if two views' predicted chains are projections of one 3D chain, every
point of view a lies on the epipolar line of some point of view b. Predicted points carry no correspondence, so the
term is an epipolar Chamfer: for each point of view a, the distance (in normalised image units) from the nearest
point of view b to its epipolar line in b, averaged over points, steps, ordered view pairs and samples. Off by
default (`LossConfig.consistency_weight = 0`).
"""

from __future__ import annotations

import torch


def skew(t: torch.Tensor) -> torch.Tensor:
    """(..., 3) -> (..., 3, 3) with skew(t) @ x = t x x."""
    x, y, z = t.unbind(-1)
    zero = torch.zeros_like(x)
    return torch.stack([zero, -z, y, z, zero, -x, -y, x, zero], dim=-1).unflatten(-1, (3, 3))


def fundamental_matrix(
    K_a: torch.Tensor, world_to_a: torch.Tensor, K_b: torch.Tensor, world_to_b: torch.Tensor
) -> torch.Tensor:
    """F (..., 3, 3) with x_b^T F x_a = 0 for pixels (homogeneous, OpenCV axes) of one 3D point seen by a and b."""
    R_a, t_a = world_to_a[..., :3, :3], world_to_a[..., :3, 3]
    R_b, t_b = world_to_b[..., :3, :3], world_to_b[..., :3, 3]
    R = R_b @ R_a.transpose(-1, -2)  # camera a -> camera b
    t = t_b - (R @ t_a.unsqueeze(-1)).squeeze(-1)
    E = skew(t) @ R  # essential matrix
    return torch.linalg.inv(K_b).transpose(-1, -2) @ E @ torch.linalg.inv(K_a)


def normalised_to_pixels(points: torch.Tensor, width: int, height: int) -> torch.Tensor:
    """vkt_chain's convention: -1 and 1 are the image's outer edges, pixel centres at integers."""
    size = points.new_tensor([width, height])
    return (points + 1) * size / 2 - 0.5


def epipolar_consistency(
    chains: torch.Tensor,  # (B, V, T, N, 2) predicted, in [-1, 1]
    view_mask: torch.Tensor,  # (B, V) bool
    intrinsics: torch.Tensor,  # (B, V, 3, 3) at the image size below
    world_to_camera: torch.Tensor,  # (B, V, 4, 4)
    width: int,
    height: int,
    min_baseline: float = 1e-6,
) -> torch.Tensor:
    """The mean epipolar Chamfer distance over ordered pairs of real views with a baseline; 0 if there is none."""
    V = chains.shape[1]
    dtype = torch.float64  # the essential matrix of nearby cameras is ill-conditioned in float32
    pixels = normalised_to_pixels(chains.to(dtype), width, height)
    homogeneous = torch.cat([pixels, torch.ones_like(pixels[..., :1])], dim=-1)  # (B, V, T, N, 3)
    K, w2c = intrinsics.to(dtype), world_to_camera.to(dtype)
    scale = 2.0 / max(width, height)  # pixels -> normalised units
    total, pairs = chains.new_zeros((), dtype=dtype), chains.new_zeros((), dtype=dtype)
    for a in range(V):
        for b in range(V):
            if a == b:
                continue
            F = fundamental_matrix(K[:, a], w2c[:, a], K[:, b], w2c[:, b])  # (B, 3, 3)
            R = w2c[:, b, :3, :3] @ w2c[:, a, :3, :3].transpose(-1, -2)
            baseline = (w2c[:, b, :3, 3] - (R @ w2c[:, a, :3, 3:]).squeeze(-1)).norm(dim=-1)  # (B,)
            use = view_mask[:, a] & view_mask[:, b] & (baseline > min_baseline)  # (B,)
            if not bool(use.any()):
                continue
            lines = torch.einsum("bij,btnj->btni", F, homogeneous[:, a])  # (B, T, N_a, 3) epipolar lines in b
            lines = lines / lines[..., :2].norm(dim=-1, keepdim=True).clamp_min(1e-12)
            distance = torch.einsum("btni,btmi->btnm", lines, homogeneous[:, b]).abs()  # (B, T, N_a, N_b) pixels
            per_sample = distance.amin(-1).mean((-1, -2)) * scale  # (B,)
            total = total + (per_sample * use).sum()
            pairs = pairs + use.sum()
    return (total / pairs.clamp_min(1)).to(chains.dtype)
