"""Siamese feature encoder, the all-pairs correlation pyramid and its windowed lookup.

The lookup samples a (2r+1)^2 window around continuous coordinates of the map feature grid. Coordinates
follow the project's raster convention ((0, 0) = top-left corner, pixel centres at +0.5), which is
exactly ``grid_sample(..., align_corners=False)`` once x is normalised by the width and y by the
height separately, so BEV and map grids of any (non-square, different) sizes are handled. The
reference implementations normalise both axes by one size and so only work on square grids.
"""

from __future__ import annotations

import math

import torch
import torch.nn.functional as F
from torch import nn

from holo.models.backbones import conv_bn_relu, resnet_layer


class SiameseEncoder(nn.Module):
    """Shared-weight ResNet encoder: [B, C, H, W] -> [B, D, H/4, W/4] (two stride-2 stages, 1x1 proj).

    Instance norm by default (as IHN and the authors): one encoder sees both BEV and map features, so
    batch norm's running statistics would mix two distributions and eval mode would differ from
    training (a batch overfit to 1.3 m in train mode scored 7.7 m in eval mode with batch norm).
    """

    def __init__(self, in_channels: int, out_channels: int, width: int = 64, norm: str = "instance") -> None:
        super().__init__()
        self.net = nn.Sequential(
            conv_bn_relu(in_channels, width, 3, 2, norm),
            resnet_layer(width, width, norm=norm),
            resnet_layer(width, 2 * width, stride=2, norm=norm),
            nn.Conv2d(2 * width, out_channels, 1),
        )

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return self.net(x)


def correlation_pyramid(f_bev: torch.Tensor, f_map: torch.Tensor, levels: int = 2) -> list[torch.Tensor]:
    """All-pairs ReLU(F_bev . F_map) and its 2x average-pooled levels, as float32 [B*Nb, 1, Hm, Wm].

    The dot product is divided by sqrt(D) (as IHN does) to keep the volume O(1) whatever D is; a
    constant factor that the ReLU and the learnt layers absorb.
    """
    b, d, hb, wb = f_bev.shape
    hm, wm = f_map.shape[-2:]
    corr = torch.einsum("bdn,bdm->bnm", f_bev.flatten(2), f_map.flatten(2)) / math.sqrt(d)
    corr = F.relu(corr).float().reshape(b * hb * wb, 1, hm, wm)
    pyramid = [corr]
    for _ in range(levels - 1):
        pyramid.append(F.avg_pool2d(pyramid[-1], 2))
    return pyramid


def window_offsets(radius: int, device: torch.device | None = None) -> torch.Tensor:
    """[(2r+1), (2r+1), 2] integer (du, dv) offsets, rows varying dv and columns du."""
    r = torch.arange(-radius, radius + 1, dtype=torch.float32, device=device)
    dv, du = torch.meshgrid(r, r, indexing="ij")
    return torch.stack([du, dv], -1)


def sample_windows(
    pyramid: list[torch.Tensor], centres: torch.Tensor, radius: int, scale: float = 1.0
) -> torch.Tensor:
    """Sample every pyramid level in a (2r+1)^2 window around K centres per BEV cell.

    Args:
        pyramid: from ``correlation_pyramid``, [B*n, 1, H, W] per level: one map per BEV cell.
        centres: [B*n, K, 2] continuous (u, v) positions on the level-0 map feature grid.
        radius: window radius r, in pixels of each level (so coarser levels see farther).
        scale: the window's step, in pixels of each level (1: every pixel).

    Returns:
        [B*n, K, levels * (2r+1)^2] correlations (rows dv, columns du), zero outside the map.
    """
    m, k, _ = centres.shape
    win = window_offsets(radius, centres.device).reshape(1, 1, -1, 2) * scale
    out = []
    for level, corr in enumerate(pyramid):
        h, w = corr.shape[-2:]
        # grid_sample's [-1, 1] coordinates, formed on the small tensors before the one broadcast add.
        to_unit = centres.new_tensor([2.0 / w, 2.0 / h])
        norm = (centres[:, :, None] * (to_unit / 2**level) - 1) + win * to_unit
        sampled = F.grid_sample(
            corr, norm.to(corr.dtype), mode="bilinear", padding_mode="zeros", align_corners=False
        )
        out.append(sampled.view(m, k, -1))
    return torch.cat(out, -1)


def lookup(pyramid: list[torch.Tensor], coords: torch.Tensor, radius: int) -> torch.Tensor:
    """Sample every pyramid level in a window around ``coords``.

    Args:
        pyramid: from ``correlation_pyramid``; level l is the map grid downsampled by 2^l.
        coords: [B, Hb, Wb, 2] continuous (u, v) positions on the level-0 map feature grid.
        radius: window radius r, in pixels of each level (so coarser levels see farther).

    Returns:
        [B, levels * (2r+1)^2, Hb, Wb] correlations, zero outside the map.
    """
    b, hb, wb, _ = coords.shape
    samples = sample_windows(pyramid, coords.reshape(b * hb * wb, 1, 2), radius)
    return samples.view(b, hb, wb, -1).permute(0, 3, 1, 2)
