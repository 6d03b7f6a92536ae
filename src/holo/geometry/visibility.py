"""What the cameras can see of a BEV grid: buildings as tall occluders, traced in the ground plane.

A BEV pixel is *seen* when the segment from some camera centre to the pixel's centre crosses no
occluder pixel more than ``tolerance_px`` before its end. So the pixels of open ground in view and the
first row of an occluder (a façade) are seen; what lies behind a building (its interior, a courtyard,
the street beyond) is not. Heights are ignored: a camera ~1.5 m above the ground does not see over a
building, and smaller occluders (cars, trees) are not traced.
"""

from __future__ import annotations

import math

import torch

from holo.errors import InputError
from holo.geometry.grid import GridSpec


def camera_visibility(
    occluders: torch.Tensor, origins_m: torch.Tensor, grid: GridSpec, tolerance_px: float = 1.0
) -> torch.Tensor:
    """Occluder masks [B, H, W] (bool, BEV grid pixels) and camera centres [B, N, 2] in the ego frame
    (forward, left; metres) -> [B, H, W] bool, True where some camera sees the pixel.

    Segments are sampled every half pixel or finer; an occluder sample within ``tolerance_px`` of the
    pixel's centre does not hide it (the pixel may be that occluder's first row)."""
    if occluders.dim() != 3 or occluders.shape[-2:] != (grid.height, grid.width):
        raise InputError(
            f"occluders must be [B, {grid.height}, {grid.width}] for this BEV grid, got {list(occluders.shape)}"
        )
    if origins_m.dim() != 3 or origins_m.shape[0] != occluders.shape[0] or origins_m.shape[-1] != 2:
        raise InputError(f"origins_m must be [B, N, 2] (forward, left) metres, got {list(origins_m.shape)}")
    if not tolerance_px >= 0:
        raise InputError(f"tolerance_px must be >= 0, got {tolerance_px}")
    occ = occluders.bool()
    b, h, w = occ.shape
    dev = occ.device
    centres = grid.pixel_centers(torch.float32, dev)  # [H, W, 2] (u, v)
    ouv = grid.metric_to_pixel(origins_m.to(dev, torch.float32))  # [B, N, 2] (u, v)
    ou, ov = ouv[..., 0], ouv[..., 1]
    reach = float(torch.stack([ou, grid.width - ou, ov, grid.height - ov]).abs().max())
    steps = max(2, math.ceil(2.0 * math.hypot(reach, reach)) + 1)
    frac = torch.linspace(0.0, 1.0, steps, device=dev)[:-1]  # the pixel itself is never its own occluder
    batch = torch.arange(b, device=dev)[:, None, None, None]
    seen = torch.zeros_like(occ)
    for n in range(ouv.shape[1]):  # one camera at a time keeps the samples at B x H x W x steps
        du = centres[None, ..., 0] - ou[:, n, None, None]  # [B, H, W]
        dv = centres[None, ..., 1] - ov[:, n, None, None]
        su = ou[:, n, None, None, None] + du[..., None] * frac  # [B, H, W, S]
        sv = ov[:, n, None, None, None] + dv[..., None] * frac
        before = torch.hypot(du, dv)[..., None] * (1.0 - frac) > tolerance_px
        inside = (su >= 0) & (su < w) & (sv >= 0) & (sv < h)
        iu, iv = su.long().clamp(0, w - 1), sv.long().clamp(0, h - 1)
        hidden = (occ[batch, iv, iu] & before & inside).any(-1)
        seen |= ~hidden
    return seen
