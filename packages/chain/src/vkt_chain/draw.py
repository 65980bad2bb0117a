"""Overlays of point sets on images, coloured as in the paper's figures: the current chain red, forecasts blue."""

from __future__ import annotations

import os
import tempfile
from collections.abc import Sequence
from pathlib import Path

import numpy as np
import torch
from PIL import Image, ImageDraw

from vkt_chain.point_set import PointSet

CURRENT = (220, 20, 20)  # the chain of the current step
FORECAST = (30, 70, 235)  # forecast chains; later steps fade towards white
OUTLINE = (255, 255, 255)  # a light rim keeps dots visible on robots of the same colour
OFF_ROBOT = (250, 200, 0)  # chain-check: points that miss the robot's pixels


def draw_point_sets(
    image: np.ndarray,
    point_sets: Sequence[PointSet],
    colours: Sequence[tuple[int, int, int]] | None = None,
    radius: float = 2.5,
) -> np.ndarray:
    """A copy of `image` (H, W, 3) uint8 with each point set's visible points drawn as dots.

    Each point set holds one view's points (N, 2). Without `colours`, the first set is red (current) and the
    rest blue, fading with the forecast step."""
    if image.ndim != 3 or image.shape[2] != 3 or image.dtype != np.uint8:
        raise ValueError(f"image must be (H, W, 3) uint8, got {image.shape} {image.dtype}")
    colours = list(colours) if colours is not None else _default_colours(len(point_sets))
    if len(colours) != len(point_sets):
        raise ValueError(f"got {len(colours)} colours for {len(point_sets)} point sets")
    canvas = Image.fromarray(image)
    pen = ImageDraw.Draw(canvas)
    for point_set, colour in zip(reversed(point_sets), reversed(colours), strict=True):  # current on top
        if point_set.pixels.ndim != 2:
            raise ValueError(f"draw one view at a time: expected pixels (N, 2), got {tuple(point_set.pixels.shape)}")
        if (point_set.width, point_set.height) != (image.shape[1], image.shape[0]):
            raise ValueError(
                f"point set is for a {point_set.width}x{point_set.height} image, "
                f"the image is {image.shape[1]}x{image.shape[0]}"
            )
        pixels = point_set.pixels.detach().cpu().to(torch.float64)[point_set.visible.cpu()].numpy()
        for u, v in pixels:
            pen.ellipse((u - radius, v - radius, u + radius, v + radius), fill=colour, outline=OUTLINE)
    return np.asarray(canvas)


def _default_colours(n: int) -> list[tuple[int, int, int]]:
    colours = [CURRENT]
    for k in range(1, n):
        fade = 0.6 * (k - 1) / max(n - 2, 1)
        colours.append(tuple(int(c + fade * (255 - c)) for c in FORECAST))
    return colours[:n]


def side_by_side(images: Sequence[np.ndarray], gap: int = 4) -> np.ndarray:
    """Images (H, W, 3) in one row, top-aligned, with a white gap after each."""
    height = max(image.shape[0] for image in images)
    padded = [np.pad(image, ((0, height - image.shape[0]), (0, gap), (0, 0)), constant_values=255) for image in images]
    return np.concatenate(padded, axis=1)


def png_path(path: str | Path) -> Path:
    """`path` if its name ends in .png, what `save_png` writes; else a ValueError naming it."""
    path = Path(path)
    if path.suffix.lower() != ".png":
        raise ValueError(f"{path}: a picture is written as PNG, so its name must end in .png, got {path.suffix!r}")
    return path


def save_png(image: np.ndarray, path: str | Path) -> Path:
    """Write `image` as a PNG atomically (a temporary file in the same folder, then a rename)."""
    path = png_path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.stem}.", suffix=".png")
    try:
        with os.fdopen(fd, "wb") as f:
            Image.fromarray(image).save(f, format="PNG")
        os.chmod(tmp, 0o644)  # mkstemp creates files readable by their owner only
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise
    return path
