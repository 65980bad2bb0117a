"""Augmentation moves the chain with the pixels: a bright pixel at a chain point lands on the moved point."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from vkt_data.augment import AugmentConfig, ChainAugmentation, swap_sides

SIZE = 64
NO_COLOUR = {"brightness": 0.0, "contrast": 0.0, "saturation": 0.0, "hue": 0.0}


def spot_sample(points: torch.Tensor) -> dict:
    """One view whose image is dark but for one bright pixel at each chain point (pixel centres)."""
    images = torch.zeros(1, 3, SIZE, SIZE)
    for u, v in points.long().tolist():
        images[0, :, v, u] = 1.0
    chains = (points + 0.5) * 2 / SIZE - 1  # normalised
    return {
        "images": images,
        "chains": chains.reshape(1, 1, -1, 2),
        "chain_visible": torch.ones(1, 1, len(points), dtype=torch.bool),
        "intrinsics": torch.eye(3).unsqueeze(0),
        "instruction": "push the left block",
    }


@pytest.mark.parametrize("seed", range(6))
@pytest.mark.parametrize("flip", ["off", "keep_words"])
def test_a_bright_pixel_at_a_chain_point_stays_within_one_pixel_of_the_moved_point(seed, flip):
    config = AugmentConfig(scale=(0.8, 1.2), degrees=20, translate=0.1, perspective=0.08, flip=flip, **NO_COLOUR)
    points = torch.tensor([[32.0, 32.0], [20.0, 41.0]])  # far enough apart that their spots never merge
    out = ChainAugmentation(config)(spot_sample(points), np.random.default_rng(seed))
    image = out["images"][0, 0]
    moved = (out["chains"][0, 0] + 1) * SIZE / 2 - 0.5
    for point, visible in zip(moved, out["chain_visible"][0, 0], strict=True):
        if not visible or not (point >= 2).all() or not (point <= SIZE - 3).all():
            continue
        u0, v0 = point.round().long().tolist()
        window = image[v0 - 2 : v0 + 3, u0 - 2 : u0 + 3]  # the warped spot (bilinear, so spread over pixels)
        assert window.sum() > 0.2, "no bright pixel near the moved chain point"
        rows, cols = torch.meshgrid(torch.arange(v0 - 2, v0 + 3.0), torch.arange(u0 - 2, u0 + 3.0), indexing="ij")
        centroid = torch.stack([(cols * window).sum(), (rows * window).sum()]) / window.sum()
        assert (centroid - point).norm() < 1.0


def test_points_pushed_out_of_the_image_become_invisible():
    config = AugmentConfig(scale=(2.0, 2.0), degrees=0, translate=0, perspective=0, **NO_COLOUR)
    points = torch.tensor([[32.0, 32.0], [2.0, 2.0]])  # doubling about the centre pushes the corner point out
    out = ChainAugmentation(config)(spot_sample(points), np.random.default_rng(0))
    assert out["chain_visible"][0, 0].tolist() == [True, False]


def test_flips_swap_left_and_right_in_the_instruction_only_when_asked():
    assert swap_sides("Put the LEFT cup left of the Right box") == "Put the RIGHT cup right of the Left box"
    flipped = AugmentConfig(flip="swap_words", flip_probability=1.0, **NO_COLOUR)
    out = ChainAugmentation(flipped)(spot_sample(torch.tensor([[10.0, 30.0]])), np.random.default_rng(0))
    assert out["instruction"] == "push the right block"
    kept = AugmentConfig(flip="keep_words", flip_probability=1.0, **NO_COLOUR)
    out = ChainAugmentation(kept)(spot_sample(torch.tensor([[10.0, 30.0]])), np.random.default_rng(0))
    assert out["instruction"] == "push the left block"


def test_colour_jitter_changes_pixels_but_not_the_chain():
    sample = spot_sample(torch.tensor([[30.0, 30.0]]))
    sample["images"] += 0.3
    config = AugmentConfig(scale=(1.0, 1.0), degrees=0, translate=0, perspective=0)
    out = ChainAugmentation(config)(sample, np.random.default_rng(1))
    assert torch.allclose(out["chains"], sample["chains"], atol=1e-5)
    assert not torch.allclose(out["images"], sample["images"].clamp(0, 1), atol=1e-3)


def test_bad_config_names_the_field():
    with pytest.raises(ValueError, match=r"AugmentConfig\.flip must be one of"):
        AugmentConfig(flip="sometimes")


def test_the_photometric_part_keeps_the_colour_jitter_and_drops_every_move():
    colour = AugmentConfig(flip="swap_words").photometric()
    assert (colour.scale, colour.degrees, colour.translate, colour.perspective, colour.flip) == ((1, 1), 0, 0, 0, "off")
    assert colour.brightness == AugmentConfig().brightness and colour.hue == AugmentConfig().hue
    assert AugmentConfig(brightness=0, contrast=0, saturation=0, hue=0).photometric() is None  # nothing is left
    images = torch.rand(2, 3, 16, 16)
    sample = {"images": images, "chains": torch.zeros(2, 1, 1, 2), "chain_visible": torch.ones(2, 1, 1, dtype=bool)}
    sample["intrinsics"], sample["instruction"] = torch.eye(3).expand(2, 3, 3), "left"
    still = ChainAugmentation(AugmentConfig(brightness=0.5, contrast=0, saturation=0, hue=0).photometric())
    out = still(sample, np.random.default_rng(0))
    shift = out["images"] - images  # a brightness shift only: the same everywhere the clamp leaves it
    inside = (out["images"] > 0) & (out["images"] < 1)
    assert torch.allclose(shift[inside], shift[inside][0].expand_as(shift[inside]), atol=1e-5)
