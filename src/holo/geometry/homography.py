"""Homographies between a BEV grid and a map tile, and the pose they encode.

Direction: ``H`` maps continuous BEV pixels (u, v, 1) to map-tile pixels (u', v', 1). The BEV grid is
centred on the ego pose, the tile on the pose it was cut at (the noisy prior), both heading-up, so

    H = A_map · T(tile⁻¹ ∘ ego) · A_bev⁻¹

with ``A`` the metric (forward, left) -> pixel affine map of each grid (``GridSpec``). Corner order
everywhere is TL, TR, BL, BR. The four-point DLT is kornia's closed form, run in float32 or float64
outside autocast; degenerate quadrilaterals are reported through a ``valid`` mask instead of NaN.
"""

from __future__ import annotations

from typing import NamedTuple

import torch
from kornia.geometry.transform import get_perspective_transform

from holo.geometry.angles import wrap_angle
from holo.geometry.grid import GridSpec
from holo.geometry.se2 import SE2

#: Smallest quadrilateral area (in squared pixels of the quad's own grid) accepted by ``dlt``.
MIN_QUAD_AREA = 1e-3


def _grid_mats(grid: GridSpec, ref: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
    dtype = ref.dtype if ref.dtype in (torch.float32, torch.float64) else torch.float32
    return (
        grid.metric_to_pixel_matrix(dtype).to(ref.device),
        grid.pixel_to_metric_matrix(dtype).to(ref.device),
    )


def relative_pose_to_homography(rel: SE2, bev: GridSpec, map_grid: GridSpec) -> torch.Tensor:
    """Ego pose relative to the tile pose ([..., 3]) -> [..., 3, 3] BEV-pixel -> tile-pixel homography."""
    a_map, _ = _grid_mats(map_grid, rel.data)
    _, a_bev_inv = _grid_mats(bev, rel.data)
    return a_map @ rel.matrix() @ a_bev_inv


def pose_to_homography(ego: SE2, tile: SE2, bev: GridSpec, map_grid: GridSpec) -> torch.Tensor:
    """World ego pose and world tile pose -> [..., 3, 3] BEV -> tile homography."""
    return relative_pose_to_homography(ego.relative_to(tile), bev, map_grid)


def apply_homography(h: torch.Tensor, points: torch.Tensor) -> torch.Tensor:
    """Apply [..., 3, 3] homographies to [..., N, 2] points."""
    ones = torch.ones_like(points[..., :1])
    p = torch.cat([points, ones], -1) @ h.transpose(-1, -2)
    return p[..., :2] / p[..., 2:]


def homography_to_relative_pose(
    h: torch.Tensor, bev: GridSpec, map_grid: GridSpec, aux_offset_px: float | None = None
) -> SE2:
    """Recover the ego pose in the tile frame from a BEV -> tile homography, as the paper does.

    The BEV centre (u_c, v_c) projects to the position; an auxiliary point (u_c, v_c + Δv) (behind the
    centre, since +v points backwards) gives the heading through
    ``θ_px = atan2(v_a' - v_c', u_a' - u_c') - atan2(Δv, 0)``. Image axes are left-handed with respect
    to yaw, so the yaw in the tile frame is ``-θ_px``. Δv defaults to a quarter of the BEV height.
    """
    dv = bev.height / 4.0 if aux_offset_px is None else float(aux_offset_px)
    uc, vc = bev.center_px
    pts = torch.tensor([[uc, vc], [uc, vc + dv]], dtype=h.dtype, device=h.device)
    proj = apply_homography(h, pts.expand(*h.shape[:-2], 2, 2))
    centre, aux = proj[..., 0, :], proj[..., 1, :]
    d = aux - centre
    theta_px = torch.atan2(d[..., 1], d[..., 0]) - torch.pi / 2
    fl = map_grid.pixel_to_metric(centre)
    return SE2.from_xy_yaw(fl, wrap_angle(-theta_px))


def homography_to_pose(
    h: torch.Tensor, tile: SE2, bev: GridSpec, map_grid: GridSpec, aux_offset_px: float | None = None
) -> SE2:
    """World ego pose from a BEV -> tile homography and the world pose the tile was cut at."""
    return tile.compose(homography_to_relative_pose(h, bev, map_grid, aux_offset_px))


def quad_is_valid(quad: torch.Tensor, min_area: float = MIN_QUAD_AREA) -> torch.Tensor:
    """[..., 4, 2] quads in TL, TR, BL, BR order -> [...] bool: finite, strictly convex, non-tiny."""
    ring = quad[..., [0, 1, 3, 2], :]  # TL, TR, BR, BL walks the boundary
    e = torch.roll(ring, -1, dims=-2) - ring
    en = torch.roll(e, -1, dims=-2)
    cross = e[..., 0] * en[..., 1] - e[..., 1] * en[..., 0]
    area = 0.5 * (
        ring[..., 0] * torch.roll(ring[..., 1], -1, -1) - torch.roll(ring[..., 0], -1, -1) * ring[..., 1]
    ).sum(-1)
    same_sign = (cross > 0).all(-1) | (cross < 0).all(-1)
    return torch.isfinite(quad).all(-1).all(-1) & same_sign & (area.abs() > min_area)


class DLTResult(NamedTuple):
    """Homographies [..., 3, 3] and a [...] mask; invalid entries hold the identity, never NaN."""

    h: torch.Tensor
    valid: torch.Tensor


def dlt(src: torch.Tensor, dst: torch.Tensor, dtype: torch.dtype = torch.float32) -> DLTResult:
    """Homography mapping the 4 ``src`` points onto the 4 ``dst`` points ([..., 4, 2] each).

    Runs in ``dtype`` (float32 or float64) with autocast disabled, so it is safe inside a bf16/fp16
    autocast region. Degenerate or non-convex quads, and non-finite results, give ``valid = False`` and
    the identity matrix (finite, differentiable) in their place.
    """
    if src.shape[-2:] != (4, 2) or dst.shape[-2:] != (4, 2):
        raise ValueError(f"dlt expects [..., 4, 2] corners, got {tuple(src.shape)} and {tuple(dst.shape)}")
    src, dst = torch.broadcast_tensors(src, dst)
    batch = src.shape[:-2]
    device_type = src.device.type
    with torch.autocast(device_type=device_type, enabled=False):
        s = src.reshape(-1, 4, 2).to(dtype)
        d = dst.reshape(-1, 4, 2).to(dtype)
        valid = quad_is_valid(s) & quad_is_valid(d)
        eye = torch.eye(3, dtype=dtype, device=src.device).expand(s.shape[0], 3, 3)
        # Solve on a safe stand-in where invalid, so no NaN reaches the graph through torch.where.
        s_safe = torch.where(valid[:, None, None], s, eye.new_tensor([[0.0, 0], [1, 0], [0, 1], [1, 1]]))
        d_safe = torch.where(valid[:, None, None], d, eye.new_tensor([[0.0, 0], [1, 0], [0, 1], [1, 1]]))
        h = get_perspective_transform(s_safe, d_safe)
        finite = torch.isfinite(h).all(-1).all(-1)
        valid = valid & finite
        h = torch.where(valid[:, None, None], torch.nan_to_num(h), eye)
    return DLTResult(h.reshape(*batch, 3, 3), valid.reshape(batch))


def homography_to_corners(h: torch.Tensor, src_corners: torch.Tensor) -> torch.Tensor:
    """Where [..., 3, 3] homographies send the [4, 2] (or [..., 4, 2]) source corners."""
    return apply_homography(h, src_corners.expand(*h.shape[:-2], 4, 2))


def displacement_to_homography(
    displacement: torch.Tensor, src_corners: torch.Tensor, dtype: torch.dtype = torch.float32
) -> DLTResult:
    """4-corner displacement [..., 4, 2] (dst - src, in destination pixels) -> homography."""
    src = src_corners.to(displacement.dtype).expand_as(displacement)
    return dlt(src, src + displacement, dtype)


def homography_to_displacement(h: torch.Tensor, src_corners: torch.Tensor) -> torch.Tensor:
    """Homography [..., 3, 3] -> 4-corner displacement [..., 4, 2] of the source corners."""
    src = src_corners.to(h.dtype)
    return homography_to_corners(h, src) - src
