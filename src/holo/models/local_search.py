"""The local-search readout of HOLO's correlation volume (holo's geometric alternative to the decoder).

The paper's head regresses a 4-corner displacement from the looked-up correlation with a CNN. That
regression reads the lateral offset and the yaw but not the position along the road (docs/model.md,
"Readouts"). This readout instead reads the correlation volume as the score of pose offsets:

- For each of ``yaw_steps`` yaw offsets around the current estimate, the BEV feature cells are
  projected with the rotated pose and a (2r+1)^2 window of every pyramid level is looked up there. The
  window sample at offset (du, dv) of a cell *is* that cell's correlation if the whole BEV moved by
  (du, dv): summed over the cells with a learned per-cell weight it scores that translation candidate.
- The candidates' scores times a learned temperature per level are the logits of one softmax over
  yaw x level x window offset. The update is the probability-weighted mean of the candidates next to
  the best one (a soft-argmax restricted to the winning mode, so two distant modes are not averaged).
- The new pose is written as the four BEV corners it puts on the tile; the head's shared path (DLT ->
  H -> pose) follows, as for the paper's 4-corner head.

Iteration i searches a window ``decay**i`` times the size of the first one (translation steps and yaw
span alike, never below ``min_scale``), coarse to fine. A refinement from a coarse stage's estimate runs
the last iterations of the schedule (the finest ones). The per-iteration logits and candidate poses go
to the loss (``HoloLoss``' readout NLL: the candidates near the true pose are the target).
"""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import NamedTuple

import torch
from torch import nn

from holo.geometry import GridSpec, apply_homography, homography_to_corners, relative_pose_to_homography
from holo.geometry.se2 import SE2
from holo.models.correlation import sample_windows, window_offsets


class SearchStep(NamedTuple):
    """One iteration's candidates: logits [B, K] and poses [B, K, 3] (tile frame), the candidates'
    spacing [B?, K, 2] (metres, radians) that sets the width of the loss' target around the truth, and
    the softmax mass [B] of the winning mode (the candidates the update averages)."""

    logits: torch.Tensor
    poses: torch.Tensor
    spacing: torch.Tensor
    mode_mass: torch.Tensor


class LocalSearchReadout(nn.Module):
    """Looked-up correlation -> scored pose candidates around the current pose -> the next pose."""

    def __init__(
        self,
        bev: GridSpec,
        map_grid: GridSpec,
        bev_feat: GridSpec,
        map_feat: GridSpec,
        corr_dim: int,
        radius: int,
        levels: int,
        yaw_span_deg: float,
        yaw_steps: int,
        decay: float,
        min_scale: float,
    ) -> None:
        super().__init__()
        if yaw_steps < 1 or yaw_steps % 2 == 0:
            raise ValueError(f"model.estimator.search.yaw_steps must be odd and >= 1, got {yaw_steps}")
        if not 0 < decay <= 1 or not 0 < min_scale <= 1:
            raise ValueError(
                f"model.estimator.search.decay and min_scale must be in (0, 1], got {decay} and {min_scale}"
            )
        if not yaw_span_deg >= 0:
            raise ValueError(f"model.estimator.search.yaw_span_deg must be >= 0, got {yaw_span_deg}")
        self.bev, self.map_grid, self.bev_feat, self.map_feat = bev, map_grid, bev_feat, map_feat
        self.radius, self.levels = radius, levels
        self.yaw_span = math.radians(yaw_span_deg)
        self.yaw_steps, self.decay, self.min_scale = yaw_steps, decay, min_scale
        # Which BEV cells to trust: a cell of empty ground correlates with any empty map cell.
        self.weight = nn.Sequential(
            nn.Conv2d(corr_dim, 32, 3, padding=1), nn.ReLU(inplace=True), nn.Conv2d(32, 1, 1)
        )
        self.log_temperature = nn.Parameter(torch.full((levels,), math.log(10.0)))
        self.level_bias = nn.Parameter(torch.zeros(levels))
        centres = bev_feat.pixel_centers().reshape(-1, 2) * (bev.width / bev_feat.width)
        self.register_buffer("centres", centres, persistent=False)
        # Window offsets of every level in map-feature pixels of level 0, [levels * (2r+1)^2, 2].
        win = window_offsets(radius).reshape(-1, 2)
        self.register_buffer("offsets", torch.cat([win * 2**lv for lv in range(levels)]), persistent=False)
        self.register_buffer(
            "offset_level", torch.arange(levels).repeat_interleave(win.shape[0]), persistent=False
        )

    def scale(self, index: int) -> float:
        """The window's size at iteration ``index`` relative to the first iteration's."""
        return max(self.decay**index, self.min_scale)

    def cell_weights(self, f_bev: torch.Tensor) -> torch.Tensor:
        """[B, D, h, w] BEV correlation features -> [B, h*w] weights summing to 1."""
        w = torch.sigmoid(self.weight(f_bev).flatten(1))
        return w / w.sum(1, keepdim=True).clamp_min(1e-6)

    def forward(
        self,
        pyramid: list[torch.Tensor],
        weights: torch.Tensor,
        pose: torch.Tensor,
        index: int,
        prior: Callable[[torch.Tensor], torch.Tensor] | None = None,
    ) -> tuple[torch.Tensor, SearchStep]:
        """Search around ``pose`` [B, 3] (tile frame) at iteration ``index`` of the schedule.

        ``prior`` maps the candidate poses [B, K, 3] to log-evidence [B, K] added to their logits (the
        exhaustive search's, when HOLO refines it). Returns the new pose's BEV corners [B, 4, 2] in
        map-tile pixels and the scored candidates.
        """
        b = pose.shape[0]
        s = self.scale(index)
        k = self.yaw_steps
        yaw_off = (
            torch.linspace(-1.0, 1.0, k, device=pose.device) * self.yaw_span * s
            if k > 1
            else pose.new_zeros(1)
        )
        rotated = pose[:, None, :].repeat(1, k, 1)
        rotated[..., 2] = rotated[..., 2] + yaw_off
        h = relative_pose_to_homography(SE2(rotated.reshape(-1, 3)), self.bev, self.map_grid)
        # Cell centres under each rotated pose, on the level-0 map feature grid: [B*K, n, 2].
        feat_per_px = self.map_feat.width / self.map_grid.width
        x = apply_homography(h, self.centres.expand(b * k, -1, -1)) * feat_per_px
        samples = self._lookup(pyramid, x.view(b, k, -1, 2), s)  # [B, K, n, levels*(2r+1)^2]
        score = torch.einsum("bn,bknc->bkc", weights, samples)
        temp = self.log_temperature.exp()[self.offset_level]
        logits = (score * temp + self.level_bias[self.offset_level]).reshape(b, -1)
        # Candidate poses: a window offset (du, dv) on the feature grid moves the ego by that many tile
        # pixels times the stride, i.e. (df, dl) = (-dv, -du) * metres per feature pixel.
        step_m = self.map_feat.mpp * s
        dfl = torch.stack([-self.offsets[:, 1], -self.offsets[:, 0]], -1) * step_m  # [C, 2]
        cand = rotated[:, :, None, :].expand(-1, -1, dfl.shape[0], -1).clone()
        cand[..., :2] = cand[..., :2] + dfl
        cand = cand.reshape(b, -1, 3)
        if prior is not None:
            logits = logits + prior(cand)
        yaw_spacing = (2 * self.yaw_span * s / (k - 1)) if k > 1 else math.radians(1.0)
        lvl_step = (2.0 ** self.offset_level.float()) * step_m
        spacing = torch.stack([lvl_step, torch.full_like(lvl_step, yaw_spacing)], -1).repeat(k, 1)
        new_pose, mass = self._mode_mean(logits, cand, spacing)
        h_new = relative_pose_to_homography(SE2(new_pose), self.bev, self.map_grid)
        corners = homography_to_corners(h_new, self.bev.corners_px(device=pose.device))
        return corners, SearchStep(logits, cand, spacing, mass)

    def _lookup(self, pyramid: list[torch.Tensor], x: torch.Tensor, s: float) -> torch.Tensor:
        """Window samples of every level around [B, K, n, 2] level-0 coordinates, offsets scaled by s."""
        b, k, n, _ = x.shape
        centres = x.permute(0, 2, 1, 3).reshape(b * n, k, 2)  # one correlation map per BEV cell
        return sample_windows(pyramid, centres, self.radius, s).view(b, n, k, -1).permute(0, 2, 1, 3)

    @staticmethod
    def _mode_mean(
        logits: torch.Tensor, cand: torch.Tensor, spacing: torch.Tensor
    ) -> tuple[torch.Tensor, torch.Tensor]:
        """Probability-weighted mean pose [B, 3] of the candidates within 1.5 spacings of the best one,
        and their share [B] of the whole softmax."""
        best = logits.argmax(1)
        idx = best[:, None, None].expand(-1, 1, 3)
        top = cand.gather(1, idx)  # [B, 1, 3]
        sp = spacing.expand(cand.shape[0], -1, -1)
        top_sp = sp.gather(1, best[:, None, None].expand(-1, 1, 2))
        d_xy = (cand[..., :2] - top[..., :2]).abs().amax(-1)
        d_yaw = (cand[..., 2] - top[..., 2]).abs()
        near = (d_xy <= 1.5 * top_sp[..., 0]) & (d_yaw <= 1.5 * top_sp[..., 1])
        p = torch.softmax(logits.masked_fill(~near, float("-inf")), 1)
        mass = (torch.softmax(logits, 1) * near).sum(1)
        return (p[..., None] * cand).sum(1), mass
