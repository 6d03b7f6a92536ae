"""HOLO-CA (paper, appendix A): attention-based fusion of Phi_bev and Phi_map instead of correlation.

Both feature maps are cut into patch tokens (a 4x4 convolution of stride 4, 256 channels), compressed to
96-d tokens and passed through 3 layers of self-attention within each modality followed by
cross-attention between them (BEV queries the map and the map queries the BEV). The token grids are
concatenated and decoded by the homography or the 3-DoF pose head. With ``warp`` and several
iterations, Phi_bev is re-warped by the current estimate and the whole fusion recomputed (which is what
makes an iteration expensive here, unlike HOLO's lookup).

Token positions carry a sinusoidal encoding of their metric (forward, left) position in their own grid,
so BEV and map tokens of different resolutions share one positional scale.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import Any

import torch
import torch.nn.functional as F
from torch import nn

from holo.config.schema import CrossAttentionSection, DataSection, EstimatorSection
from holo.geometry import GridSpec, apply_homography, homography_to_corners, homography_to_relative_pose
from holo.models.homography_head import HomographyHead
from holo.models.pose_head import PoseHead
from holo.models.pose_state import PoseState, float32_region, prior_state, stack_states


def metric_position_encoding(grid: GridSpec, dim: int, max_extent_m: float) -> torch.Tensor:
    """[H*W, dim] sin/cos encoding of the (forward, left) metres of each pixel centre of ``grid``."""
    if dim % 4:
        raise ValueError(f"model.ca.token_dim must be divisible by 4, got {dim}")
    fl = grid.pixel_to_metric(grid.pixel_centers()).reshape(-1, 2)  # [HW, 2]
    n = dim // 4
    # Wavelengths from two token sizes up to twice the largest grid, geometrically spaced.
    wl = torch.logspace(math.log10(2 * grid.mpp), math.log10(2 * max_extent_m), n)
    ang = fl.unsqueeze(-1) * (2 * math.pi / wl)  # [HW, 2, n]
    return torch.cat([ang.sin(), ang.cos()], -1).flatten(1)


class AttentionLayer(nn.Module):
    """Pre-norm multi-head attention (queries from x, keys/values from y) plus a residual MLP.

    Written on ``F.scaled_dot_product_attention`` rather than ``nn.MultiheadAttention``, whose fused
    inference path hides the attention products from FLOP counters.
    """

    def __init__(self, dim: int, heads: int) -> None:
        super().__init__()
        if dim % heads:
            raise ValueError(f"model.ca.token_dim {dim} is not divisible by model.ca.heads {heads}")
        self.heads = heads
        self.norm_q, self.norm_kv, self.norm_mlp = nn.LayerNorm(dim), nn.LayerNorm(dim), nn.LayerNorm(dim)
        self.q, self.kv, self.proj = nn.Linear(dim, dim), nn.Linear(dim, 2 * dim), nn.Linear(dim, dim)
        self.mlp = nn.Sequential(nn.Linear(dim, 2 * dim), nn.GELU(), nn.Linear(2 * dim, dim))

    def split(self, t: torch.Tensor) -> torch.Tensor:
        return t.unflatten(-1, (self.heads, -1)).transpose(1, 2)  # [B, heads, L, d]

    def forward(self, x: torch.Tensor, y: torch.Tensor) -> torch.Tensor:
        k, v = self.kv(self.norm_kv(y)).chunk(2, -1)
        a = F.scaled_dot_product_attention(self.split(self.q(self.norm_q(x))), self.split(k), self.split(v))
        x = x + self.proj(a.transpose(1, 2).flatten(2))
        return x + self.mlp(self.norm_mlp(x))


class FusionLayer(nn.Module):
    """Self-attention in each modality, then cross-attention in both directions."""

    def __init__(self, dim: int, heads: int) -> None:
        super().__init__()
        self.self_bev, self.self_map = AttentionLayer(dim, heads), AttentionLayer(dim, heads)
        self.cross_bev, self.cross_map = AttentionLayer(dim, heads), AttentionLayer(dim, heads)

    def forward(self, b: torch.Tensor, m: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        b, m = self.self_bev(b, b), self.self_map(m, m)
        return self.cross_bev(b, m), self.cross_map(m, b)


def warp_bev(phi: torch.Tensor, g: torch.Tensor, grid: GridSpec) -> torch.Tensor:
    """Resample Phi_bev so that ``out(p) = phi(G p)`` for BEV pixel p ([B, 3, 3] G, pixel-centre exact)."""
    with float32_region(phi):
        p = grid.pixel_centers(device=phi.device).reshape(1, -1, 2).expand(phi.shape[0], -1, -1)
        q = apply_homography(g, p)
        norm = torch.stack([2 * q[..., 0] / grid.width - 1, 2 * q[..., 1] / grid.height - 1], -1)
        norm = norm.view(phi.shape[0], grid.height, grid.width, 2)
    return F.grid_sample(phi, norm.to(phi.dtype), mode="bilinear", padding_mode="zeros", align_corners=False)


class CrossAttentionEstimator(nn.Module):
    """(Phi_bev, Phi_map) -> per-iteration estimates through patch tokens and attention (HOLO-CA)."""

    readout = "regression"  # its head regresses the update from the attended features

    def __init__(
        self,
        bev: GridSpec,
        map_grid: GridSpec,
        feature_dim: int,
        patch: int = CrossAttentionSection.patch,
        embed_dim: int = CrossAttentionSection.embed_dim,
        token_dim: int = CrossAttentionSection.token_dim,
        layers: int = CrossAttentionSection.layers,
        heads: int = CrossAttentionSection.heads,
        warp: bool = CrossAttentionSection.warp,
        head: str = EstimatorSection.head,
        iterations: int = 1,
        decoder_width: int = EstimatorSection.decoder_width,
        translation_scale_m: float = DataSection.noise_m,
        yaw_scale_rad: float = math.radians(DataSection.noise_deg),
    ) -> None:
        super().__init__()
        if iterations < 1 or (iterations > 1 and not warp):
            raise ValueError(
                f"HOLO-CA needs iterations >= 1, and warp for more than one (got {iterations}, {warp})"
            )
        self.bev, self.map_grid, self.iterations = bev, map_grid, iterations
        self.bev_tok, self.map_tok = bev.scaled(patch), map_grid.scaled(patch)
        self.embed_bev = nn.Conv2d(feature_dim, embed_dim, patch, patch)
        self.embed_map = nn.Conv2d(feature_dim, embed_dim, patch, patch)
        self.compress = nn.Linear(embed_dim, token_dim)
        self.layers = nn.ModuleList(FusionLayer(token_dim, heads) for _ in range(layers))
        extent = max(bev.height_m, bev.width_m, map_grid.height_m, map_grid.width_m)
        self.register_buffer(
            "pos_bev", metric_position_encoding(self.bev_tok, token_dim, extent), persistent=False
        )
        self.register_buffer(
            "pos_map", metric_position_encoding(self.map_tok, token_dim, extent), persistent=False
        )
        hw = (self.bev_tok.height, self.bev_tok.width)
        if head == "homography":
            unit = map_grid.width / self.map_tok.width
            self.head: nn.Module = HomographyHead(2 * token_dim, decoder_width, hw, bev, map_grid, unit)
        elif head == "pose":
            self.head = PoseHead(
                2 * token_dim, decoder_width, hw, bev, map_grid, translation_scale_m, yaw_scale_rad
            )
        else:
            raise ValueError(f"model.estimator.head must be 'homography' or 'pose', got {head!r}")

    def fuse(self, phi_bev: torch.Tensor, map_tokens: torch.Tensor) -> torch.Tensor:
        """Attention over BEV and map tokens -> concatenated [B, 2*token_dim, h_bev, w_bev] map."""
        b = self.compress(self.embed_bev(phi_bev).flatten(2).transpose(1, 2)) + self.pos_bev
        m = map_tokens
        for layer in self.layers:
            b, m = layer(b, m)
        hb, wb, hm, wm = self.bev_tok.height, self.bev_tok.width, self.map_tok.height, self.map_tok.width
        b = b.transpose(1, 2).reshape(b.shape[0], -1, hb, wb)
        m = m.transpose(1, 2).reshape(m.shape[0], -1, hm, wm)
        if (hm, wm) != (hb, wb):  # the decoder needs both on one grid; resample the map tokens to the BEV's
            m = F.interpolate(m, size=(hb, wb), mode="bilinear", align_corners=False)
        return torch.cat([b, m], 1)

    def latency_stages(self, phi_bev: torch.Tensor, phi_map: torch.Tensor) -> dict[str, Callable[[], Any]]:
        """The iterations as a callable, for ``holo bench``."""
        return {"pose estimator (all iterations)": lambda: self(phi_bev, phi_map)}

    def forward(self, phi_bev: torch.Tensor, phi_map: torch.Tensor) -> dict[str, list[torch.Tensor]]:
        prior = prior_state(self.bev, self.map_grid, phi_bev.shape[0], phi_bev.device)
        map_tokens = self.compress(self.embed_map(phi_map).flatten(2).transpose(1, 2)) + self.pos_map
        state, states = prior, []
        src = self.bev.corners_px(device=phi_bev.device)
        for k in range(self.iterations):
            # Iteration k sees Phi_bev warped by G = H_k^-1 H_0, i.e. as if the prior were the estimate H_k;
            # its prediction H_pred (made from the prior) therefore composes as H_pred H_0^-1 H_k.
            with float32_region(phi_bev):
                h0_inv = torch.linalg.inv(prior.h)
                g = torch.linalg.inv(state.h.detach()) @ prior.h
            warped = phi_bev if k == 0 else warp_bev(phi_bev, g, self.bev)
            pred = self.head(self.fuse(warped, map_tokens), prior)
            with float32_region(phi_bev):
                h = pred.h @ h0_inv @ state.h
                corners = homography_to_corners(h, src)
                pose = homography_to_relative_pose(h, self.bev, self.map_grid).data
            state = PoseState(h, corners, pose, pred.valid)  # invalid: pred.h is H_0, so H_k is kept
            states.append(state)
        return stack_states(states)
