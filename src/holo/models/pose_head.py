"""Direct 3-DoF pose head (the paper's ablation of the homography head).

The decoder regresses a pose increment (forward, left, yaw) in the frame of the current estimate,
scaled by ``translation_scale_m`` and ``yaw_scale_rad`` so that unit outputs span the prior noise. The
homography and corners are derived from the pose only for a uniform output.
"""

from __future__ import annotations

import torch
from torch import nn

from holo.geometry import SE2, GridSpec, homography_to_corners, relative_pose_to_homography
from holo.models.homography_head import CorrelationDecoder
from holo.models.pose_state import PoseState, float32_region


class PoseHead(nn.Module):
    """Fused features -> pose increment -> composed pose -> H (always valid)."""

    def __init__(
        self,
        in_channels: int,
        width: int,
        grid_hw: tuple[int, int],
        bev: GridSpec,
        map_grid: GridSpec,
        translation_scale_m: float,
        yaw_scale_rad: float,
    ) -> None:
        super().__init__()
        self.bev, self.map_grid = bev, map_grid
        self.decoder = CorrelationDecoder(in_channels, width, grid_hw, 3, (1, 1))
        self.register_buffer(
            "scale", torch.tensor([translation_scale_m, translation_scale_m, yaw_scale_rad]), persistent=False
        )

    def forward(self, feats: torch.Tensor, state: PoseState) -> PoseState:
        out = self.decoder(feats)
        with float32_region(feats):
            delta = SE2(out.float().flatten(1) * self.scale)
            pose = SE2(state.pose).compose(delta)
            h = relative_pose_to_homography(pose, self.bev, self.map_grid)
            corners = homography_to_corners(h, self.bev.corners_px(device=feats.device))
        return PoseState(h, corners, pose.data, torch.ones_like(state.valid))
