"""2D augmentation that moves the chain with the pixels.

Each view draws one homography H (scale, rotation and translation about the image centre, then a perspective
distortion of the corners, and optionally a horizontal flip). The image is warped by H (kornia) and every chain
point of that view, all T steps, is mapped by the same H; points pushed out of the image become invisible.
Colour jitter (brightness, contrast, saturation, hue) changes pixels only. A flip mirrors the scene, so by
default flips stay off; `flip="swap_words"` flips and swaps "left" and "right" in the instruction (the authors'
release flips without changing the words, which teaches the wrong side). Randomness comes from the sample's
own generator, so a sample is the same however many workers load it.
"""

from __future__ import annotations

import re
from dataclasses import dataclass, replace

import numpy as np
import torch

FLIPS = ("off", "swap_words", "keep_words")
_SIDES = re.compile(r"\b(left|right)\b", flags=re.IGNORECASE)


@dataclass(frozen=True)
class AugmentConfig:
    scale: tuple[float, float] = (0.9, 1.1)
    degrees: float = 10.0  # rotation, uniform in [-degrees, degrees]
    translate: float = 0.1  # fraction of the image size, uniform in [-translate, translate] per axis
    perspective: float = 0.1  # corner displacement, fraction of the image size
    brightness: float = 0.2
    contrast: float = 0.2
    saturation: float = 0.2
    hue: float = 0.02  # fraction of a full turn
    flip: str = "off"  # "off", "swap_words" (flip and swap left/right), "keep_words" (the release)
    flip_probability: float = 0.5

    def __post_init__(self) -> None:
        if self.flip not in FLIPS:
            raise ValueError(f"AugmentConfig.flip must be one of {FLIPS}, got {self.flip!r}")
        if not 0 < self.scale[0] <= self.scale[1]:
            raise ValueError(f"AugmentConfig.scale must be an increasing positive range, got {self.scale}")
        for name in ("degrees", "translate", "perspective", "brightness", "contrast", "saturation", "hue"):
            if getattr(self, name) < 0:
                raise ValueError(f"AugmentConfig.{name} must be non-negative, got {getattr(self, name)}")

    def photometric(self) -> AugmentConfig | None:
        """Its colour jitter alone (no scaling, rotation, translation, perspective or flip), for samples whose
        targets the homography would not move (actions, not chains); None when it has no colour jitter."""
        colour = replace(self, scale=(1.0, 1.0), degrees=0.0, translate=0.0, perspective=0.0, flip="off")
        return colour if any((self.brightness, self.contrast, self.saturation, self.hue)) else None


def swap_sides(instruction: str) -> str:
    """'put the left cup on the right' -> 'put the right cup on the left', keeping capitals."""

    def swap(match: re.Match) -> str:
        word = match.group(0)
        other = "right" if word.lower() == "left" else "left"
        if word.isupper():
            return other.upper()
        return other.capitalize() if word[0].isupper() else other

    return _SIDES.sub(swap, instruction)


def random_homography(config: AugmentConfig, size: int, flip: bool, rng: np.random.Generator) -> np.ndarray:
    """A 3x3 map of pixel coordinates (pixel centres at integers) of a size x size image."""
    c = (size - 1) / 2
    angle = np.deg2rad(rng.uniform(-config.degrees, config.degrees))
    s = rng.uniform(*config.scale)
    tx, ty = rng.uniform(-config.translate, config.translate, size=2) * size
    centre = np.array([[1, 0, -c], [0, 1, -c], [0, 0, 1.0]])
    rotate_scale = np.array(
        [[s * np.cos(angle), -s * np.sin(angle), 0], [s * np.sin(angle), s * np.cos(angle), 0], [0, 0, 1]]
    )
    back = np.array([[1, 0, c + tx], [0, 1, c + ty], [0, 0, 1.0]])
    H = back @ rotate_scale @ centre
    if config.perspective > 0:
        corners = np.array([[0, 0], [size - 1, 0], [size - 1, size - 1], [0, size - 1]], dtype=np.float64)
        moved = corners + rng.uniform(-config.perspective, config.perspective, size=(4, 2)) * size
        H = _homography(corners, moved) @ H
    if flip:
        H = np.array([[-1, 0, size - 1], [0, 1, 0], [0, 0, 1.0]]) @ H
    return H / H[2, 2]


def _homography(source: np.ndarray, target: np.ndarray) -> np.ndarray:
    """The homography taking 4 source points to 4 target points (direct linear transform)."""
    rows = []
    for (x, y), (u, v) in zip(source, target, strict=True):
        rows.append([x, y, 1, 0, 0, 0, -u * x, -u * y, -u])
        rows.append([0, 0, 0, x, y, 1, -v * x, -v * y, -v])
    _, _, vt = np.linalg.svd(np.asarray(rows))
    return vt[-1].reshape(3, 3)


class ChainAugmentation:
    """Callable on a sample dict (images (V, 3, S, S), chains (V, T, N, 2) normalised, instruction)."""

    def __init__(self, config: AugmentConfig):
        self.config = config

    @staticmethod
    def _kornia():
        """kornia, imported by the first augmented sample: a stage that never augments (evaluation, head fitting)
        saves its import, about 0.3-0.5 s a process on 2 cores."""
        import kornia

        return kornia

    def __call__(self, sample: dict, rng: np.random.Generator) -> dict:
        config, images = self.config, sample["images"]
        views, size = images.shape[0], images.shape[-1]
        flip = config.flip != "off" and rng.random() < config.flip_probability
        H = torch.tensor(
            np.stack([random_homography(config, size, flip, rng) for _ in range(views)]), dtype=torch.float32
        )  # (V, 3, 3)
        warped = self._kornia().geometry.transform.warp_perspective(images, H, (size, size), align_corners=True)
        pixels = (sample["chains"] + 1) * size / 2 - 0.5  # (V, T, N, 2)
        homogeneous = torch.cat([pixels, torch.ones_like(pixels[..., :1])], dim=-1)
        mapped = torch.einsum("vij,vtnj->vtni", H, homogeneous)
        depth = mapped[..., 2:]
        moved = mapped[..., :2] / depth.clamp_min(1e-6)
        chains = (moved + 0.5) * 2 / size - 1
        visible = sample["chain_visible"] & (depth[..., 0] > 0) & (chains.abs() <= 1).all(-1)
        out = dict(sample)
        out["images"] = self._colour(warped, rng)
        out["chains"] = torch.where(visible[..., None], chains, torch.zeros_like(chains))
        out["chain_visible"] = visible
        out["intrinsics"] = H @ sample["intrinsics"]  # a general image-plane map after the warp
        if flip and config.flip == "swap_words":
            out["instruction"] = swap_sides(sample["instruction"])
        return out

    def _colour(self, images: torch.Tensor, rng: np.random.Generator) -> torch.Tensor:
        c = self.config
        brightness = float(rng.uniform(-c.brightness, c.brightness))
        contrast = float(rng.uniform(1 - c.contrast, 1 + c.contrast))
        saturation = float(rng.uniform(1 - c.saturation, 1 + c.saturation))
        hue = float(rng.uniform(-c.hue, c.hue)) * 2 * np.pi
        enhance = self._kornia().enhance
        images = enhance.adjust_brightness(images, brightness)
        images = enhance.adjust_contrast(images, contrast)
        images = enhance.adjust_saturation(images, saturation)
        images = enhance.adjust_hue(images, hue)
        return images.clamp(0, 1)
