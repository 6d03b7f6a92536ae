import math

import cv2
import numpy as np
import pytest
import torch
from hypothesis import assume, given, settings
from hypothesis import strategies as st

from holo.geometry import (
    SE2,
    GridSpec,
    apply_homography,
    displacement_to_homography,
    dlt,
    homography_to_corners,
    homography_to_displacement,
    homography_to_pose,
    homography_to_relative_pose,
    inv3x3,
    pose_to_homography,
    relative_pose_to_homography,
)

BEV = GridSpec(256, 256, 0.25)
MAP = GridSpec(256, 256, 0.5)
GRID_PAIRS = [
    (BEV, MAP),
    (GridSpec(128, 128, 0.5), MAP),  # the paper's cross-resolution setting
    (GridSpec(96, 160, 0.4), GridSpec(200, 120, 0.6)),  # non-square both sides
]

pose_st = st.tuples(st.floats(-2000, 2000), st.floats(-2000, 2000), st.floats(-math.pi, math.pi))
noise_st = st.tuples(st.floats(-40, 40), st.floats(-40, 40), st.floats(-math.pi, math.pi))


@settings(max_examples=60, deadline=None)
@given(pose_st, noise_st, st.sampled_from(range(len(GRID_PAIRS))))
def test_pose_homography_round_trip(ego, noise, pair):
    bev, map_grid = GRID_PAIRS[pair]
    ego = SE2(torch.tensor(ego, dtype=torch.float64))
    tile = ego.compose(SE2(torch.tensor(noise, dtype=torch.float64)))
    h = pose_to_homography(ego, tile, bev, map_grid)
    back = homography_to_pose(h, tile, bev, map_grid)
    assert torch.linalg.norm(back.xy - ego.xy) < 1e-4
    assert abs(float(torch.remainder(back.yaw - ego.yaw + math.pi, 2 * math.pi) - math.pi)) < 1e-5


def test_homography_maps_world_points_consistently():
    bev, map_grid = GRID_PAIRS[2]
    ego = SE2(torch.tensor([12.0, -4.0, 0.7], dtype=torch.float64))
    tile = SE2(torch.tensor([0.0, 3.0, -0.4], dtype=torch.float64))
    h = pose_to_homography(ego, tile, bev, map_grid)
    world = torch.tensor([[15.0, -2.0], [5.0, 1.0]], dtype=torch.float64)
    uv_bev = bev.metric_to_pixel(ego.inverse().apply(world))
    uv_map = map_grid.metric_to_pixel(tile.inverse().apply(world))
    torch.testing.assert_close(apply_homography(h, uv_bev), uv_map)


def test_identity_relative_pose_maps_centre_to_centre():
    h = relative_pose_to_homography(SE2.identity(dtype=torch.float64), BEV, MAP)
    c = apply_homography(h, torch.tensor([[128.0, 128.0], [128.0, 0.0]], dtype=torch.float64))
    # BEV top edge is 32 m ahead -> 64 map pixels above the tile centre.
    torch.testing.assert_close(c, torch.tensor([[128.0, 128.0], [128.0, 64.0]], dtype=torch.float64))


def test_yaw_near_pi_wraps():
    tile = SE2(torch.tensor([0.0, 0.0, math.pi - 0.01], dtype=torch.float64))
    ego = SE2(torch.tensor([3.0, 1.0, -math.pi + 0.02], dtype=torch.float64))  # 0.03 rad apart across +-pi
    rel = homography_to_relative_pose(pose_to_homography(ego, tile, BEV, MAP), BEV, MAP)
    assert rel.yaw.item() == pytest.approx(0.03, abs=1e-9)
    world = homography_to_pose(pose_to_homography(ego, tile, BEV, MAP), tile, BEV, MAP)
    assert world.yaw.item() == pytest.approx(-math.pi + 0.02, abs=1e-9)


def test_dlt_matches_opencv():
    rng = np.random.default_rng(1)
    src = BEV.corners_px(torch.float64)
    for _ in range(20):
        dst = src.numpy() * 0.6 + rng.uniform(-30, 30, (4, 2)) + 40
        ref = cv2.getPerspectiveTransform(src.numpy().astype(np.float32), dst.astype(np.float32))
        for dtype, tol in ((torch.float64, 1e-6), (torch.float32, 1e-3)):
            res = dlt(src, torch.from_numpy(dst), dtype=dtype)
            assert bool(res.valid)
            h = (res.h / res.h[2, 2]).double().numpy()
            # Compare where the matrices send points rather than raw entries (scale-free).
            pts = np.array([[10.0, 10.0], [200.0, 50.0], [128.0, 128.0]])
            a = cv2.perspectiveTransform(pts[None], h)[0]
            b = cv2.perspectiveTransform(pts[None], ref)[0]
            np.testing.assert_allclose(a, b, atol=tol * 100)


def test_displacement_round_trip_batched():
    bev, map_grid = GRID_PAIRS[2]
    rel = SE2(torch.tensor([[5.0, -3.0, 0.2], [-10.0, 8.0, -2.5]], dtype=torch.float64))
    h = relative_pose_to_homography(rel, bev, map_grid)
    src = bev.corners_px(torch.float64)
    disp = homography_to_displacement(h, src)
    res = displacement_to_homography(disp, src, dtype=torch.float64)
    assert res.valid.all()
    torch.testing.assert_close(homography_to_corners(res.h, src), src + disp)
    back = homography_to_relative_pose(res.h, bev, map_grid)
    torch.testing.assert_close(back.data, rel.data)


def test_degenerate_quads_are_flagged_not_nan():
    src = BEV.corners_px(torch.float64)
    collapsed = torch.zeros(4, 2, dtype=torch.float64)
    collinear = torch.tensor([[0.0, 0.0], [1.0, 1.0], [2.0, 2.0], [3.0, 3.0]], dtype=torch.float64)
    bowtie = src[[0, 1, 3, 2]]  # TL, TR, BR, BL read as TL, TR, BL, BR: self-intersecting
    nan = torch.full((4, 2), float("nan"), dtype=torch.float64)
    good = src * 0.5 + 10
    dst = torch.stack([collapsed, collinear, bowtie, nan, good])
    res = dlt(src.expand(5, 4, 2), dst)
    assert res.valid.tolist() == [False, False, False, False, True]
    assert torch.isfinite(res.h).all()
    torch.testing.assert_close(res.h[0], torch.eye(3))


def test_gradients_finite_and_dlt_float32_under_autocast():
    src = BEV.corners_px()
    disp = (torch.randn(3, 4, 2) * 5).requires_grad_()
    with torch.autocast("cpu", dtype=torch.bfloat16):
        res = displacement_to_homography(disp, src)
        assert res.h.dtype == torch.float32
        pose = homography_to_relative_pose(res.h, BEV, MAP)
        loss = pose.xy.square().sum() + pose.yaw.abs().sum()
    loss.backward()
    assert torch.isfinite(disp.grad).all() and disp.grad.abs().sum() > 0


def test_gradient_through_degenerate_quad_is_finite():
    src = BEV.corners_px()
    disp = torch.zeros(1, 4, 2)
    disp[0, 1] = torch.tensor([-256.0, 0.0])  # TR onto TL: degenerate
    disp.requires_grad_()
    res = displacement_to_homography(disp, src)
    assert not res.valid.any()
    res.h.sum().backward()
    assert torch.isfinite(disp.grad).all()


@settings(max_examples=50, deadline=None)
@given(st.lists(st.floats(-3, 3), min_size=9, max_size=9))
def test_inv3x3_matches_the_matrix_inverse(values):
    m = torch.tensor(values, dtype=torch.float64).view(3, 3) + 4 * torch.eye(3, dtype=torch.float64)
    assume(abs(torch.linalg.det(m)) > 1e-2)
    assert torch.allclose(inv3x3(m), torch.linalg.inv(m), atol=1e-9)
    k = torch.tensor([[1266.4, 0.0, 816.3], [0.0, 1266.4, 491.5], [0.0, 0.0, 1.0]])
    assert torch.allclose(inv3x3(k[None].expand(2, 3, 3)) @ k, torch.eye(3), atol=1e-6)
