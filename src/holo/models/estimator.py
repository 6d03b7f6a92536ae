"""HOLO's homography-guided pose estimator: correlation computed once, then N cheap lookup iterations.

Each iteration projects the centres of the BEV feature grid into the map feature grid with the current
homography (detached by default, as in RAFT; ``detach_lookup: false`` lets the gradient flow through
the lookup coordinates, as the authors' code and IHN do), looks up a (2r+1)^2 window of both correlation levels there,
appends the projected-coordinate offset from the prior (2 channels) and lets the head update the
estimate. Only the head runs per iteration, which is why the marginal cost of an iteration is small.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import Any

import torch
from torch import nn

from holo.config.schema import DataSection, EstimatorSection, SearchReadoutSection
from holo.geometry import GridSpec, apply_homography
from holo.models.correlation import SiameseEncoder, correlation_pyramid, lookup
from holo.models.homography_head import HomographyHead, state_from_corners
from holo.models.local_search import LocalSearchReadout
from holo.models.pose_head import PoseHead
from holo.models.pose_state import PoseState, float32_region, pose_state, prior_state, stack_states

#: How the looked-up correlation becomes the next estimate: the paper's CNN regression of the corner
#: displacement, or holo's scored local search over pose offsets (``holo.models.local_search``).
READOUTS = ("regression", "search")

#: Correlation features are computed at 1/4 of the BEV and map grids (paper, Sec. 3.4).
FEATURE_STRIDE = 4


class CorrelationEstimator(nn.Module):
    """(Phi_bev, Phi_map) -> per-iteration poses and homographies, BEV and map grids of any sizes."""

    def __init__(
        self,
        bev: GridSpec,
        map_grid: GridSpec,
        feature_dim: int,
        corr_dim: int = EstimatorSection.corr_dim,
        encoder_width: int = EstimatorSection.encoder_width,
        radius: int = EstimatorSection.radius,
        levels: int = EstimatorSection.levels,
        iterations: int = EstimatorSection.iterations,
        decoder_width: int = EstimatorSection.decoder_width,
        head: str = EstimatorSection.head,
        translation_scale_m: float = DataSection.noise_m,
        yaw_scale_rad: float = math.radians(DataSection.noise_deg),
        encoder_norm: str = EstimatorSection.encoder_norm,
        detach_lookup: bool = EstimatorSection.detach_lookup,
        readout: str = EstimatorSection.readout,
        search: SearchReadoutSection | None = None,
    ) -> None:
        super().__init__()
        if iterations < 1:
            raise ValueError(f"model.estimator.iterations must be >= 1, got {iterations}")
        self.bev, self.map_grid = bev, map_grid
        self.bev_feat, self.map_feat = bev.scaled(FEATURE_STRIDE), map_grid.scaled(FEATURE_STRIDE)
        if self.map_feat.height % 2 ** (levels - 1) or self.map_feat.width % 2 ** (levels - 1):
            raise ValueError(f"map feature grid {self.map_feat} cannot be pooled into {levels} levels")
        self.radius, self.levels, self.iterations = radius, levels, iterations
        self.encoder = SiameseEncoder(feature_dim, corr_dim, encoder_width, encoder_norm)
        self.detach_lookup = detach_lookup
        in_ch = levels * (2 * radius + 1) ** 2 + 2
        hw = (self.bev_feat.height, self.bev_feat.width)
        if readout not in READOUTS:
            raise ValueError(f"model.estimator.readout must be one of {list(READOUTS)}, got {readout!r}")
        if readout == "search" and head != "homography":
            raise ValueError(
                "model.estimator.readout 'search' updates the corners: it needs head 'homography'"
            )
        self.readout = readout
        if readout == "search":
            sc = search or SearchReadoutSection()
            self.search = LocalSearchReadout(
                bev,
                map_grid,
                self.bev_feat,
                self.map_feat,
                corr_dim,
                radius,
                levels,
                float(sc.yaw_span_deg),
                int(sc.yaw_steps),
                float(sc.decay),
                float(sc.min_scale),
            )
        elif head == "homography":
            unit = map_grid.width / self.map_feat.width
            self.head: nn.Module = HomographyHead(in_ch, decoder_width, hw, bev, map_grid, unit)
        elif head == "pose":
            self.head = PoseHead(in_ch, decoder_width, hw, bev, map_grid, translation_scale_m, yaw_scale_rad)
        else:
            raise ValueError(f"model.estimator.head must be 'homography' or 'pose', got {head!r}")
        # BEV feature-cell centres in full-resolution BEV pixels, [Hb'*Wb', 2].
        centres = self.bev_feat.pixel_centers().reshape(-1, 2) * FEATURE_STRIDE
        self.register_buffer("centres", centres, persistent=False)

    def project(self, h: torch.Tensor) -> torch.Tensor:
        """[B, 3, 3] BEV->map homographies -> [B, Hb', Wb', 2] coordinates on the map feature grid."""
        uv = apply_homography(h, self.centres.expand(h.shape[0], -1, -1))
        uv = uv * (self.map_feat.width / self.map_grid.width)
        return uv.view(h.shape[0], self.bev_feat.height, self.bev_feat.width, 2)

    def latency_stages(self, phi_bev: torch.Tensor, phi_map: torch.Tensor) -> dict[str, Callable[[], Any]]:
        """The correlation volume and the iterations as callables, for ``holo bench``."""
        return {
            "correlation (encoder + volume)": lambda: correlation_pyramid(
                self.encoder(phi_bev), self.encoder(phi_map), self.levels
            ),
            "pose estimator (all iterations)": lambda: self(phi_bev, phi_map),
        }

    def forward(
        self,
        phi_bev: torch.Tensor,
        phi_map: torch.Tensor,
        init_pose: torch.Tensor | None = None,
        iterations: int | None = None,
        prior: Callable[[torch.Tensor], torch.Tensor] | None = None,
    ) -> dict[str, list[torch.Tensor]]:
        """Per-iteration estimates from the prior, or from ``init_pose`` [B, 3] (tile frame: a coarse
        stage's estimate). The offset channel is measured from the starting estimate either way.
        ``iterations`` (default: the configured number) may be 0: the starting estimate is returned.
        ``prior`` (search readout only): log-evidence of candidate poses [B, K, 3] -> [B, K] added to
        each iteration's candidate logits."""
        f_bev, f_map = self.encoder(phi_bev), self.encoder(phi_map)
        if init_pose is None:
            state = prior_state(self.bev, self.map_grid, phi_bev.shape[0], phi_bev.device)
        else:
            state = pose_state(init_pose, self.bev, self.map_grid)
        states = []
        with float32_region(phi_bev):
            pyramid = correlation_pyramid(f_bev, f_map, self.levels)
            x0 = self.project(state.h)
        n = self.iterations if iterations is None else iterations
        if n == 0:
            return stack_states([state])
        if self.readout == "search":
            return self._search(f_bev, pyramid, state, n, prior)
        if prior is not None:
            raise ValueError("a prior over candidate poses needs model.estimator.readout 'search'")
        for _ in range(n):
            with float32_region(phi_bev):
                x = self.project(state.h.detach() if self.detach_lookup else state.h)
                feats = torch.cat([lookup(pyramid, x, self.radius), (x - x0).permute(0, 3, 1, 2)], 1)
            state = self.head(feats, state)
            states.append(state)
        return stack_states(states)

    def _search(
        self,
        f_bev: torch.Tensor,
        pyramid: list[torch.Tensor],
        state: PoseState,
        n: int,
        prior: Callable[[torch.Tensor], torch.Tensor] | None,
    ) -> dict:
        """The local-search readout's iterations; from a coarse estimate, the last ``n`` of the schedule."""
        states, steps = [], []
        with float32_region(f_bev):
            weights = self.search.cell_weights(f_bev.float())
            for i in range(self.iterations - n, self.iterations):
                corners, step = self.search(pyramid, weights, state.pose.detach(), i, prior)
                state = state_from_corners(corners, state, self.bev, self.map_grid)
                states.append(state)
                steps.append(step)
        out = stack_states(states, steps)
        # Where the first iteration (the widest window) put its mass decides the mode the later ones
        # refine: its share in the winning mode is the estimate's confidence.
        out["confidence"] = steps[0].mode_mass.detach()
        return out
