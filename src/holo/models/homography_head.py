"""The 4-corner homography head: fused features -> corner displacement -> DLT -> H -> pose.

The head keeps an estimate (``PoseState``) and refines it: the decoder predicts the displacement of the
four BEV corners in map-feature pixels, which is added to the current corner positions (in map-tile
pixels) before the DLT. All geometry runs in float32 with autocast disabled.
"""

from __future__ import annotations

import math

import torch
from torch import nn

from holo.geometry import GridSpec, dlt, homography_to_relative_pose
from holo.models.pose_state import PoseState, float32_region


class CorrelationDecoder(nn.Module):
    """Conv trunk that halves a [B, C, h, w] feature map until its short side is <= 2, then pools.

    A 1x1 convolution first mixes the channels at full size (a 3x3 there would dominate the cost of an
    iteration); each later stage is max-pool then 3x3 conv, GroupNorm, ReLU. The output is adaptively
    averaged to ``out_size`` and projected to ``out_channels``.
    """

    def __init__(
        self,
        in_channels: int,
        width: int,
        grid_hw: tuple[int, int],
        out_channels: int,
        out_size: tuple[int, int],
    ) -> None:
        super().__init__()
        stages = max(0, math.floor(math.log2(min(grid_hw) / 2)))
        layers: list[nn.Module] = [
            nn.Conv2d(in_channels, width, 1),
            nn.GroupNorm(8, width),
            nn.ReLU(inplace=True),
        ]
        for _ in range(stages):
            layers += [
                nn.MaxPool2d(2),
                nn.Conv2d(width, width, 3, padding=1),
                nn.GroupNorm(8, width),
                nn.ReLU(True),
            ]
        layers += [nn.AdaptiveAvgPool2d(out_size), nn.Conv2d(width, out_channels, 1)]
        self.net = nn.Sequential(*layers)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return self.net(x)


class HomographyHead(nn.Module):
    """Decode a 4-corner displacement and update H by DLT; the pose follows from H (paper, Sec. 3.5).

    The 2x2 output cells are the corners in row-major order, i.e. the project's TL, TR, BL, BR.
    ``unit_px`` converts decoder units (map-feature pixels) into map-tile pixels. Where the DLT is
    degenerate the previous estimate is kept and ``valid`` is False.
    """

    def __init__(
        self,
        in_channels: int,
        width: int,
        grid_hw: tuple[int, int],
        bev: GridSpec,
        map_grid: GridSpec,
        unit_px: float,
    ) -> None:
        super().__init__()
        self.bev, self.map_grid, self.unit_px = bev, map_grid, unit_px
        self.decoder = CorrelationDecoder(in_channels, width, grid_hw, 2, (2, 2))

    def forward(self, feats: torch.Tensor, state: PoseState) -> PoseState:
        out = self.decoder(feats)
        with float32_region(feats):
            delta = out.float().flatten(2).transpose(1, 2) * self.unit_px  # [B, 4, 2]
            return state_from_corners(state.corners + delta, state, self.bev, self.map_grid)


def state_from_corners(
    corners: torch.Tensor, state: PoseState, bev: GridSpec, map_grid: GridSpec
) -> PoseState:
    """The estimate whose BEV corners land on ``corners`` [B, 4, 2] (map-tile pixels): DLT -> H -> pose.
    Where the DLT is degenerate the previous ``state`` is kept and ``valid`` is False."""
    src = bev.corners_px(device=corners.device).expand_as(corners)
    h, valid = dlt(src, corners)
    h = torch.where(valid[:, None, None], h, state.h)
    corners = torch.where(valid[:, None, None], corners, state.corners)
    pose = homography_to_relative_pose(h, bev, map_grid).data
    return PoseState(h, corners, pose, valid)
