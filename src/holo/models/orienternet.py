"""OrienterNet-style learned exhaustive matching (``model.name: orienternet``), the paper's matching baseline.

holo's BEV perception and map encoder give Phi_bev and Phi_map (as in HOLO); 1x1 heads project them to
unit ``match_dim``-vectors, and the BEV head adds a confidence c in (0, 1) per cell. Every candidate pose
of the prior's range (every yaw at ``yaw_step_deg``, every map-pixel shift; ``PoseVolume``) is scored by
the confidence-weighted cosine similarity of the rotated BEV features with the map features,

    S(pose) = τ Σ_u c(u) <f(u), m(pose · u)> / Σ_u c(u),

and a log-softmax over the whole volume gives log P(pose | images, map), returned as ``log_volume``
(uncertainty for free). Training minimises the negative log-likelihood of the true pose's cell
(``loss.lambda_nll``) plus HOLO's semantic BCE terms; inference takes the most likely candidate with
parabolic sub-cell refinement. One estimate, so the output lists have one element (docs/model.md).
"""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import Any

import torch
import torch.nn.functional as F
from omegaconf import DictConfig
from torch import nn

from holo.config.schema import OrienterNetSection
from holo.errors import InputError
from holo.geometry import SE2, GridSpec, homography_to_corners, relative_pose_to_homography
from holo.models.bev import BEVPerception, check_inputs
from holo.models.kinds import LEARNED_CALIBRATION, LocalizationModel
from holo.models.map_encoder import MapEncoder
from holo.models.pose_volume import PoseVolume, batch_prior_yaw, volume_nll

#: Radius (map cells) of the neighbourhood of the best candidate whose probability is the confidence.
CONFIDENCE_RADIUS_PX = 3


class OrienterNet(LocalizationModel):
    """BEV perception + map encoder + exhaustive matching; ``forward(batch)`` -> docs/model.md outputs."""

    def __init__(
        self,
        bev: BEVPerception,
        map_encoder: MapEncoder,
        volume: PoseVolume,
        feature_dim: int,
        match_dim: int = OrienterNetSection.match_dim,
        temperature: float = OrienterNetSection.temperature,
    ) -> None:
        super().__init__()
        if match_dim < 1 or not temperature > 0:
            raise ValueError("model.orienternet: match_dim must be >= 1 and temperature > 0")
        self.bev, self.map_encoder, self.volume = bev, map_encoder, volume
        self.bev_grid, self.map_grid = volume.bev_grid, volume.map_grid
        self.bev_head = nn.Conv2d(feature_dim, match_dim + 1, 1)
        self.map_head = nn.Conv2d(feature_dim, match_dim, 1)
        self.log_temperature = nn.Parameter(torch.tensor(math.log(temperature)))

    fusion_calibration = LEARNED_CALIBRATION

    def bev_network(self) -> BEVPerception:
        return self.bev

    def estimate_volume(self) -> PoseVolume:
        return self.volume

    def latency_stages(self, batch: dict) -> dict[str, Callable[[], Any]]:
        phi_bev, _ = self.bev(batch)
        phi_map, _ = self.map_encoder(batch["map"])
        return self.bev.latency_stages(batch) | {
            "map encoder": lambda: self.map_encoder(batch["map"]),
            "pose volume (all yaws x shifts)": lambda: self.scores(phi_bev, phi_map, batch_prior_yaw(batch)),
            "whole model": lambda: self(batch),
        }

    def check_batch(self, batch: dict[str, torch.Tensor]) -> None:
        check_inputs(batch, self.bev, self.bev_grid, self.map_grid)

    def scores(
        self, phi_bev: torch.Tensor, phi_map: torch.Tensor, prior_yaw: torch.Tensor | None = None
    ) -> torch.Tensor:
        """Features -> S [B, n_yaw, 2r+1, 2r+1] (-inf outside the support; ``prior_yaw`` [B] orients a box)."""
        f = self.bev_head(phi_bev.float())
        feat, conf = F.normalize(f[:, :-1], dim=1), torch.sigmoid(f[:, -1:])
        m = F.normalize(self.map_head(phi_map.float()), dim=1)
        with torch.autocast(device_type=phi_bev.device.type, enabled=False):
            corr = self.volume.correlate(self.volume.prefilter(feat * conf), m)
        # Σ c in map cells: the template samples one BEV point per map cell.
        area = conf.sum((1, 2, 3)) * (self.bev_grid.mpp / self.map_grid.mpp) ** 2
        return self.volume.mask(
            corr * (self.log_temperature.exp() / area.clamp(min=1.0))[:, None, None, None], prior_yaw
        )

    def pick(self, volume: torch.Tensor) -> dict[str, Any]:
        """``volume``: log-probabilities (or scores: they are renormalised) of the candidates."""
        log_volume = torch.log_softmax(volume.flatten(1), 1).view_as(volume)
        pose, best, _ = self.volume.refine(log_volume)
        h = relative_pose_to_homography(SE2(pose.double()), self.bev_grid, self.map_grid).float()
        return {
            "pose_tile": [pose],
            "homography": [h],
            "corners": [homography_to_corners(h, self.bev_grid.corners_px(device=h.device))],
            "valid": [torch.isfinite(best)],
            "pose_volume": log_volume,  # the candidates of the estimate (sequential localization)
            "confidence": peak_probability(log_volume, CONFIDENCE_RADIUS_PX),
        }

    def stage_names(self) -> list[str]:
        return ["learned matcher"]

    def describe(self) -> str:
        return f"{self.bev.mode} BEV + learned matcher"

    def forward(self, batch: dict[str, torch.Tensor]) -> dict[str, Any]:
        self.check_batch(batch)
        phi_bev, bev_logits = self.bev(batch)
        phi_map, map_logits = self.map_encoder(batch["map"])
        score = self.scores(phi_bev, phi_map, batch_prior_yaw(batch))
        log_volume = torch.log_softmax(score.flatten(1), 1).view_as(score)
        out = {
            **self.pick(log_volume.detach()),
            "bev_logits": bev_logits,
            "map_logits": map_logits,
            "log_volume": log_volume,
        }
        if "pose_gt_tile" in batch:  # the pose term of the loss (HoloLoss reads it), also logged in eval
            out["nll"] = volume_nll(log_volume, self.volume, batch["pose_gt_tile"])
        return out


def peak_probability(log_volume: torch.Tensor, radius_px: int) -> torch.Tensor:
    """[B, n_yaw, S, S] log-probabilities -> [B]: the probability that the pose lies within ``radius_px``
    map cells of the most likely candidate (any yaw)."""
    p = log_volume.exp().sum(1)  # [B, S, S] over yaws
    ns = p.shape[-1]
    idx = log_volume.flatten(1).argmax(1) % (ns * ns)
    i, j = idx // ns, idx % ns
    sv = torch.arange(ns, device=p.device)
    near = (sv[None, :, None] - i[:, None, None]) ** 2 + (sv[None, None, :] - j[:, None, None]) ** 2
    return (p * (near <= radius_px**2)).flatten(1).sum(1)


def build_orienternet(
    cfg: DictConfig,
    bev: BEVPerception,
    map_encoder: MapEncoder,
    feature_dim: int,
    bev_grid: GridSpec,
    map_grid: GridSpec,
) -> OrienterNet:
    """The matcher of ``cfg`` (``model.orienternet`` keys, ``data.noise_*`` for the searched range)."""
    o = cfg.model.orienternet
    try:
        volume = PoseVolume(
            bev_grid,
            map_grid,
            cfg.data.noise_m,
            cfg.data.noise_deg,
            yaw_step_deg=o.yaw_step_deg,
            yaw_margin_deg=o.yaw_margin_deg,
            translation_margin_m=o.translation_margin_m,
            yaw_chunk=o.yaw_chunk,
            support=o.support,
        )
        return OrienterNet(
            bev,
            map_encoder,
            volume,
            feature_dim,
            match_dim=o.match_dim,
            temperature=o.temperature,
        )
    except (InputError, ValueError) as exc:
        raise InputError(f"model.orienternet: {exc}") from exc
