"""Assembly of HOLO and its variants from a config: ``build_model(cfg)``.

``model.name`` picks the fusion (``holo``: correlation + lookup iterations; ``holo_ca``: attention;
``template``: the non-learned exhaustive matcher; ``orienternet``: learned exhaustive matching), ``model.coarse.enabled`` adds the exhaustive search
as a coarse stage in front of HOLO's iterations (coarse-to-fine, holo's own),
``model.estimator.head`` the decoder (``homography`` or ``pose``), ``model.bev_input`` the BEV source
(``camera`` or ``oracle``). See docs/model.md for every key.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import torch
from omegaconf import DictConfig
from torch import nn

from holo.config import check_prior_noise, grids
from holo.errors import InputError
from holo.geometry import GridSpec
from holo.models.bev import BEVPerception, build_bev, check_inputs
from holo.models.estimator import CorrelationEstimator
from holo.models.holo_ca import CrossAttentionEstimator
from holo.models.kinds import LocalizationModel
from holo.models.map_encoder import MapEncoder
from holo.models.orienternet import build_orienternet
from holo.models.pose_volume import PoseVolume, batch_prior_yaw
from holo.models.template import TemplateMatcher, build_template, margin_confidence

MODEL_NAMES = ("holo", "holo_ca", "template", "orienternet")


class HOLO(LocalizationModel):
    """BEV perception + map encoder + pose estimator; ``forward(batch)`` -> the output dict of docs/model.md."""

    def __init__(
        self,
        bev: BEVPerception,
        map_encoder: MapEncoder,
        estimator: nn.Module,
        grids: tuple[GridSpec, GridSpec],
        coarse: TemplateMatcher | None = None,
        coarse_iterations: int | None = None,
        search_weight: float = 0.0,
    ):
        super().__init__()
        self.bev, self.map_encoder, self.estimator = bev, map_encoder, estimator
        self.bev_grid, self.map_grid = grids
        self.coarse = coarse
        self.coarse_iterations = coarse_iterations  # refinement iterations after the coarse stage
        self.search_weight = search_weight  # the search's LLR in the refining iterations' logits

    def check_batch(self, batch: dict[str, torch.Tensor]) -> None:
        check_inputs(batch, self.bev, self.bev_grid, self.map_grid)

    def bev_network(self) -> BEVPerception:
        return self.bev

    def exhaustive_search(self) -> TemplateMatcher | None:
        return self.coarse

    def searches_only(self) -> bool:
        """Whether the search's estimate is final (a coarse stage and no refinement iteration)."""
        return self.coarse is not None and self.coarse_iterations == 0

    def estimate_volume(self) -> PoseVolume | None:
        return self.coarse if self.searches_only() else None

    def graph_kind(self) -> str:
        return "bev" if self.searches_only() else "poses"

    def latency_stages(self, batch: dict) -> dict[str, Callable[[], Any]]:
        bev, stages = self.bev, self.bev.latency_stages(batch)
        phi_bev, bev_logits = bev(batch)
        yaw = batch_prior_yaw(batch)
        if self.coarse is not None:
            prob = batch["bev_target"] if bev.mode == "oracle" else torch.sigmoid(bev_logits)
            stages["exhaustive search"] = lambda: self.coarse.search(prob, batch["map"], yaw)
        if not self.searches_only():
            stages["map encoder"] = lambda: self.map_encoder(batch["map"])
            phi_map, _ = self.map_encoder(batch["map"])
            stages |= self.estimator.latency_stages(phi_bev, phi_map)
        return stages | {"whole model": lambda: self(batch)}

    def stage_names(self) -> list[str]:
        if self.searches_only():
            return ["exhaustive search"]
        n = self.estimator.iterations if self.coarse_iterations is None else self.coarse_iterations
        return [f"HOLO iteration {i + 1}" for i in range(n)]

    def describe(self) -> str:
        parts = [f"{self.bev.mode} BEV"]
        if self.coarse is not None:
            parts.append("exhaustive search")
        n = 0 if self.searches_only() else len(self.stage_names())
        if n:
            parts.append(f"{n} HOLO iteration{'s' if n > 1 else ''} ({self.estimator.readout} readout)")
        return " + ".join(parts)

    def forward(self, batch: dict[str, torch.Tensor]) -> dict[str, Any]:
        self.check_batch(batch)
        phi_bev, bev_logits = self.bev(batch)
        init, prior = None, None
        if self.coarse is not None:
            # Coarse-to-fine: an exhaustive search of this model's BEV probabilities (the true masks for
            # the oracle) over the tile gives the estimate the iterations start from.
            prob = batch["bev_target"] if self.bev.mode == "oracle" else torch.sigmoid(bev_logits.detach())
            volume = self.coarse.search_scores(prob.float(), batch["map"], batch_prior_yaw(batch))
            if self.searches_only() and not self.training:
                # The search's estimate is final: the map encoder and estimator would run for nothing.
                # The map belief reported is the search's, as for model.name=template.
                map_logits = self.coarse.map_logits(batch["map"])
                return {**self.pick(volume), "bev_logits": bev_logits, "map_logits": map_logits}
            init, score, margin = self.coarse.refine(volume)
            if self.search_weight > 0:

                def prior(cand: torch.Tensor) -> torch.Tensor:
                    return self.search_weight * self.coarse.sample(volume, cand)

        phi_map, map_logits = self.map_encoder(batch["map"])
        kw = {} if init is None else {"init_pose": init, "iterations": self.coarse_iterations, "prior": prior}
        out = self.estimator(phi_bev, phi_map, **kw)
        out["bev_logits"], out["map_logits"] = bev_logits, map_logits
        if init is not None:
            out["coarse_pose_tile"], out["search_score"], out["search_margin"] = init, score, margin
            # The search's margin over distant candidates says more than the iterates' spread does.
            out["confidence"] = margin_confidence(margin)
        return out

    def pick(self, volume: torch.Tensor) -> dict[str, Any]:
        if not self.searches_only():
            return super().pick(volume)
        out = self.coarse.pick(volume)
        return {**out, "coarse_pose_tile": out["pose_tile"][0]}


def build_model(cfg: DictConfig, template_bev: BEVPerception | None = None) -> LocalizationModel:
    """The model described by ``cfg`` (sections ``grid``, ``data``, ``model``), untrained. A template
    matcher on a camera BEV (``model.name: template``, ``model.bev_input: camera``) takes that BEV
    network as ``template_bev`` (``holo.inference.build_from_config`` loads it from
    ``model.template.bev_checkpoint``): this factory reads no file."""
    check_prior_noise(float(cfg.data.noise_m), float(cfg.data.noise_deg))
    bev_grid, map_grid = grids(cfg)
    m = cfg.model
    name = m.name
    if name not in MODEL_NAMES:
        raise InputError(f"config field 'model.name' is {name!r}, expected one of {list(MODEL_NAMES)}")
    if name == "template":  # non-learned exhaustive search (holo.models.template)
        mode = m.bev_input
        if mode not in ("camera", "oracle"):
            raise InputError(f"config field 'model.bev_input' is {mode!r}, expected 'camera' or 'oracle'")
        if (mode == "camera") != (template_bev is not None):
            raise InputError(
                "model.name=template: model.bev_input=camera matches the BEV of a camera checkpoint "
                "(model.template.bev_checkpoint), oracle takes none"
            )
        return build_template(cfg, bev_grid, map_grid, bev=template_bev)
    dim = cfg.model.feature_dim
    n_classes = m.n_classes
    bev = build_bev(cfg)
    try:
        me = cfg.model.map_encoder
        map_encoder = MapEncoder(
            dim, n_classes, int(me.embed_dim), int(me.vgg_blocks), int(me.decoder_dim), me.weights
        )
        if name == "orienternet":
            return build_orienternet(cfg, bev, map_encoder, dim, bev_grid, map_grid)
        est = cfg.model.estimator
        head_kwargs = dict(
            head=est.head,
            iterations=int(est.iterations),
            decoder_width=int(est.decoder_width),
            translation_scale_m=est.translation_scale_m,
            yaw_scale_rad=est.yaw_scale_rad,
        )
        if name == "holo":
            estimator: nn.Module = CorrelationEstimator(
                bev_grid,
                map_grid,
                dim,
                corr_dim=int(est.corr_dim),
                encoder_width=int(est.encoder_width),
                radius=int(est.radius),
                levels=int(est.levels),
                encoder_norm=est.encoder_norm,
                detach_lookup=est.detach_lookup,
                readout=est.readout,
                search=est.search,
                **head_kwargs,
            )
        else:
            ca = cfg.model.ca
            estimator = CrossAttentionEstimator(
                bev_grid,
                map_grid,
                dim,
                patch=int(ca.patch),
                embed_dim=int(ca.embed_dim),
                token_dim=int(ca.token_dim),
                layers=int(ca.layers),
                heads=int(ca.heads),
                warp=bool(ca.warp),
                **head_kwargs,
            )
    except ValueError as exc:
        if isinstance(exc, InputError):
            raise
        raise InputError(f"config: {exc}") from exc
    coarse, refine, weight = None, None, 0.0
    if name == "holo" and m.coarse.enabled:
        coarse = build_template(cfg, bev_grid, map_grid, section="model.coarse")
        refine = m.coarse.refine_iterations
        if refine is not None and not 0 <= int(refine) <= estimator.iterations:
            raise InputError(
                f"model.coarse.refine_iterations must be in [0, {estimator.iterations}] or null, got {refine}"
            )
        refine = None if refine is None else int(refine)
        weight = float(m.coarse.refine_search_weight)
        if not weight >= 0 or (weight > 0 and est.readout != "search"):
            raise InputError(
                "model.coarse.refine_search_weight must be >= 0, and above 0 only with "
                f"model.estimator.readout 'search', got {weight} with readout {est.readout!r}"
            )
    return HOLO(bev, map_encoder, estimator, (bev_grid, map_grid), coarse, refine, weight)
