import math

import pytest
import torch

from holo.geometry import SE2, GridSpec


def test_paper_grids():
    bev = GridSpec.from_extent(64, 64, 0.25)
    tile = GridSpec.from_extent(128, 128, 0.5)
    assert (bev.height, bev.width) == (256, 256)
    assert (tile.height, tile.width) == (256, 256)
    assert GridSpec.from_extent(64, 64, 0.5).height == 128
    assert bev.scaled(4) == GridSpec(64, 64, 1.0)
    with pytest.raises(ValueError, match="whole number"):
        GridSpec.from_extent(64, 64, 0.3)
    with pytest.raises(ValueError, match="positive"):
        GridSpec(0, 10, 0.5)


def test_known_pixels_non_square():
    g = GridSpec(100, 60, 0.5)  # 50 m forward/back, 30 m across
    # The centre, a point 10 m ahead, and a point 5 m to the left.
    fl = torch.tensor([[0.0, 0.0], [10.0, 0.0], [0.0, 5.0]], dtype=torch.float64)
    uv = g.metric_to_pixel(fl)
    torch.testing.assert_close(
        uv, torch.tensor([[30.0, 50.0], [30.0, 30.0], [20.0, 50.0]], dtype=torch.float64)
    )
    torch.testing.assert_close(g.pixel_to_metric(uv), fl)
    hom = torch.cat([fl, torch.ones(3, 1, dtype=torch.float64)], 1)
    torch.testing.assert_close((hom @ g.metric_to_pixel_matrix().T)[:, :2], uv)
    torch.testing.assert_close(
        g.pixel_to_metric_matrix() @ g.metric_to_pixel_matrix(), torch.eye(3, dtype=torch.float64)
    )
    # Pixel centres: the top-left pixel's centre is at (0.5, 0.5).
    assert g.pixel_centers()[0, 0].tolist() == [0.5, 0.5]
    assert g.pixel_centers().shape == (100, 60, 2)
    assert g.corners_px().tolist() == [[0, 0], [60, 0], [0, 100], [60, 100]]  # TL, TR, BL, BR


def test_heading_north_tile_is_north_up_east_right():
    g = GridSpec(256, 256, 0.5)
    tile = SE2(torch.tensor([100.0, 200.0, math.pi / 2], dtype=torch.float64))
    world = torch.tensor([[110.0, 200.0], [100.0, 210.0]], dtype=torch.float64)  # 10 m east, 10 m north
    uv = g.metric_to_pixel(tile.inverse().apply(world))
    torch.testing.assert_close(uv[0], torch.tensor([148.0, 128.0], dtype=torch.float64))  # right of centre
    torch.testing.assert_close(uv[1], torch.tensor([128.0, 108.0], dtype=torch.float64))  # above centre


def test_heading_east_tile_has_north_on_the_left():
    g = GridSpec(256, 256, 0.5)
    tile = SE2(torch.tensor([0.0, 0.0, 0.0], dtype=torch.float64))
    uv = g.metric_to_pixel(tile.inverse().apply(torch.tensor([[0.0, 10.0]], dtype=torch.float64)))
    torch.testing.assert_close(uv[0], torch.tensor([108.0, 128.0], dtype=torch.float64))
