"""Overlays: the current chain in red, forecasts in blue, invisible points left out, PNGs written whole."""

from __future__ import annotations

import numpy as np
import pytest
import torch
from PIL import Image

from vkt_chain import PointSet, draw_point_sets, save_png
from vkt_chain.draw import CURRENT, FORECAST


def test_overlay_colours_current_red_and_forecast_blue_and_skips_invisible_points(tmp_path):
    image = np.zeros((40, 60, 3), dtype=np.uint8)
    current = PointSet(torch.tensor([[10.0, 10.0], [50.0, 30.0]]), torch.tensor([True, False]), 60, 40)
    forecast = PointSet(torch.tensor([[30.0, 20.0]]), torch.tensor([True]), 60, 40)
    overlay = draw_point_sets(image, [current, forecast])
    assert tuple(overlay[10, 10]) == CURRENT
    assert tuple(overlay[20, 30]) == FORECAST
    assert tuple(overlay[30, 50]) == (0, 0, 0)  # invisible: not drawn
    assert image.sum() == 0  # the input is left alone
    path = save_png(overlay, tmp_path / "figures" / "overlay.png")
    assert np.array_equal(np.asarray(Image.open(path)), overlay)
    assert list(path.parent.iterdir()) == [path]  # no temporary file left behind


def test_overlay_refuses_a_point_set_for_another_image_size():
    point_set = PointSet(torch.zeros(1, 2), torch.ones(1, dtype=torch.bool), 64, 64)
    with pytest.raises(ValueError, match="point set is for a 64x64 image, the image is 60x40"):
        draw_point_sets(np.zeros((40, 60, 3), dtype=np.uint8), [point_set])
