"""A non-learned baseline: exhaustive search of the BEV semantics over the map tile (``model.name: template``).

For every candidate yaw in the prior's range the BEV class probabilities are rotated and resampled to
the map resolution (one ``grid_sample`` for all yaws), and every translation of the tile is scored at
once by FFT cross-correlation with a per-class log-likelihood ratio:

    LLR(pose) = Σ_c Σ_u fp(u) [p_c(u) log(q_c/π_c) + (1 - p_c(u)) log((1 - q_c)/(1 - π_c))]
              = Σ_c corr(A_c, p_c fp) + corr(Σ_c B_c, fp),
    A_c = logit q_c - logit π_c,   B_c = log(1 - q_c) - log(1 - π_c),

with p the BEV probability, fp the BEV footprint (both rotated to the candidate yaw), q_c(u) the
probability that BEV class c is present given the map around tile pixel u, and π_c its marginal. A and
B vanish outside the tile, so pixels there contribute 0. q_c depends on the distance of u to the map's
class-c pixels, in bands (roads: the OSM centre lines, whose drivable area reaches metres beyond them;
buildings: inside or near a footprint). The classes are the map's (``map.classes``): roads and
buildings, then any feature classes, each with its own class model. The best candidate is refined to sub-pixel and sub-step by
parabolas through its neighbours. Outputs follow docs/model.md (one iteration); see docs/model.md,
"Template matcher", for the config keys.
"""

from __future__ import annotations

import itertools
import math
from collections.abc import Callable
from typing import Any

import torch
import torch.nn.functional as F
from omegaconf import DictConfig, OmegaConf
from torch import nn

from holo.config import map_classes
from holo.config.schema import SearchSection, TemplateSection
from holo.data.batch import check_batch
from holo.errors import InputError
from holo.geometry import GridSpec
from holo.geometry.visibility import camera_visibility
from holo.models.bev import check_inputs
from holo.models.class_model import DEFAULT_BUILDING, DEFAULT_ROAD, ClassModel, class_model_from_config
from holo.models.kinds import LocalizationModel
from holo.models.pose_state import pose_state, stack_states
from holo.models.pose_volume import PoseVolume, batch_prior_yaw, volume_nll

#: Clamp of probabilities before logs, so 0/1 oracle masks give finite logits.
EPS = 1e-4


def _disk_dilate(mask: torch.Tensor, radius_px: float) -> torch.Tensor:
    """[B, 1, H, W] 0/1 -> 1 where a mask pixel lies within ``radius_px`` (centre to centre)."""
    r = math.floor(radius_px)
    if r < 1:
        return mask
    d = torch.arange(-r, r + 1, dtype=mask.dtype, device=mask.device)
    kernel = ((d[:, None] ** 2 + d[None, :] ** 2) <= radius_px**2 + 1e-6).to(mask.dtype)
    return (F.conv2d(mask, kernel[None, None], padding=r) > 0.5).to(mask.dtype)


class TemplateMatcher(PoseVolume, LocalizationModel):
    """Exhaustive BEV-to-map search; ``forward(batch)`` -> the output dict of docs/model.md.

    ``bev`` is None for the oracle (``batch['bev_target']`` as probabilities), else a BEV perception
    module whose ``bev_logits`` (sigmoid) are matched.
    """

    def __init__(
        self,
        bev_grid: GridSpec,
        map_grid: GridSpec,
        noise_m: float,
        noise_deg: float,
        road: ClassModel | tuple[ClassModel, ...] = DEFAULT_ROAD,
        building: ClassModel | tuple[ClassModel, ...] = DEFAULT_BUILDING,
        features: dict[str, ClassModel | tuple[ClassModel, ...]] | None = None,
        rings_m: tuple[float, ...] = (),
        yaw_step_deg: float = SearchSection.yaw_step_deg,
        yaw_margin_deg: float = SearchSection.yaw_margin_deg,
        translation_margin_m: float = SearchSection.translation_margin_m,
        yaw_chunk: int = SearchSection.yaw_chunk,
        bev: nn.Module | None = None,
        visible_m: float | None = SearchSection.visible_m,
        support: str = SearchSection.support,
        occlusion: bool = TemplateSection.occlusion,
    ) -> None:
        try:
            super().__init__(
                bev_grid,
                map_grid,
                noise_m,
                noise_deg,
                yaw_step_deg,
                yaw_margin_deg,
                translation_margin_m,
                yaw_chunk,
                support,
            )
        except InputError as exc:
            raise InputError(f"model.template: {exc}") from exc
        self._check_rings(rings_m)
        n_rings = len(rings_m) + 1
        features = dict(features or {})
        #: The map's classes in channel order: road, building, then the feature classes.
        self.class_names = ("road", "building", *features)
        per_ring = []
        for name, cm in (("road", road), ("building", building), *features.items()):
            models = (cm,) * n_rings if isinstance(cm, ClassModel) else tuple(cm)
            if len(models) != n_rings:
                raise InputError(
                    f"model.template.{name}: {len(models)} class models for {n_rings} range rings (rings_m {list(rings_m)})"
                )
            if len({m.bands_m for m in models}) != 1:
                raise InputError(f"model.template.{name}: every range ring needs the same bands_m")
            per_ring.append(models)
        #: Class models (one per map class) per range ring: a camera BEV blurs with the distance from the ego.
        self.ring_models = tuple(zip(*per_ring, strict=True))
        self.classes = self.ring_models[0]  # the bands; the nearest ring's probabilities for map_logits
        self.rings_m = tuple(float(r) for r in rings_m)
        if visible_m is not None and not visible_m > 0:
            raise InputError(f"model.template.visible_m must be > 0 or null, got {visible_m}")
        #: BEV pixels farther than this from the ego are unknown (not matched): a sensor's range.
        self.visible_m = None if visible_m is None else float(visible_m)
        self.register_buffer("rings", self._ring_masks(), False)
        self.bev = bev
        if occlusion and bev is not None:
            raise InputError(
                "model.template.occlusion hides what the cameras cannot see of the oracle BEV: it needs "
                "model.bev_input=oracle (a camera BEV is what the cameras see already)"
            )
        #: Oracle BEV only: pixels no camera sees past the true buildings are unknown.
        self.occlusion = bool(occlusion)

    @staticmethod
    def _check_rings(rings_m: tuple[float, ...]) -> None:
        if list(rings_m) != sorted(rings_m) or any(not r > 0 for r in rings_m):
            raise InputError(f"model.template.rings_m must be increasing and > 0, got {list(rings_m)}")

    def set_rings(self, rings_m: tuple[float, ...]) -> None:
        """New range rings, every ring starting from the nearest ring's class models (then refit them)."""
        self._check_rings(rings_m)
        self.rings_m = tuple(float(r) for r in rings_m)
        self.ring_models = (self.classes,) * (len(rings_m) + 1)
        self.rings = self._ring_masks().to(self.rings.device)

    def _ring_masks(self) -> torch.Tensor:
        """[R, Hb, Wb] 0/1: the BEV pixels whose centre lies in each ring of distance from the ego."""
        g = self.bev_grid
        uv = g.pixel_centers(torch.float64)
        r = (uv - torch.tensor([g.width / 2.0, g.height / 2.0], dtype=torch.float64)).norm(dim=-1) * g.mpp
        bounds = (0.0, *self.rings_m, math.inf)
        seen = r < (math.inf if self.visible_m is None else self.visible_m)
        return torch.stack([((r >= lo) & (r < hi) & seen).float() for lo, hi in itertools.pairwise(bounds)])

    @property
    def n_classes(self) -> int:
        return len(self.class_names)

    def band_levels(self, map_input: torch.Tensor) -> torch.Tensor:
        """[B, C, Hm, Wm] map input -> [B, C, Hm, Wm] long: per class, the index of the pixel's band."""
        out = []
        for ch, cm in enumerate(self.classes):
            m = (map_input[:, ch : ch + 1].float() > 0.5).float()
            level = torch.full(m.shape, len(cm.bands_m), dtype=torch.long, device=m.device)
            # Widest band first, so nearer bands overwrite it.
            for k in reversed(range(len(cm.bands_m))):
                level = level.masked_fill(_disk_dilate(m, cm.bands_m[k] / self.map_grid.mpp) > 0, k)
            out.append(level)
        return torch.cat(out, 1)

    def map_probabilities(self, map_input: torch.Tensor) -> torch.Tensor:
        """[B, C, Hm, Wm] map input -> q [B, R, C, Hm, Wm]: P(BEV class | map) per tile pixel, for the
        BEV pixels of each range ring."""
        level = self.band_levels(map_input)
        return torch.stack(
            [
                torch.stack(
                    [torch.tensor(cm.probs, device=level.device)[level[:, c]] for c, cm in enumerate(models)],
                    1,
                )
                for models in self.ring_models
            ],
            1,
        )

    def _prefilter(self, bev_prob: torch.Tensor, footprint: torch.Tensor | None = None) -> torch.Tensor:
        """[B, C, Hb, Wb] -> [B, (C+1)R, Hb, Wb]: per range ring, the probabilities and the footprint
        inside it, box-filtered to the map resolution. ``footprint`` [B, Hb, Wb] (1: seen) defaults to all seen."""
        # Zero padding: the footprint's edge gets the same blur as the probabilities.
        rings = self.rings.to(bev_prob.device)[None, :, None]  # [1, R, 1, Hb, Wb]
        p = bev_prob.float()
        if footprint is None:  # the search's hot path: no per-pixel product
            fp = torch.ones_like(p[:, :1])
        else:
            fp = footprint[:, None].float()
            p = p * fp
        src = torch.cat([p, fp], 1)[:, None] * rings
        return self.prefilter(src.flatten(1, 2))

    def bev_probabilities(self, batch: dict[str, torch.Tensor]) -> tuple[torch.Tensor, torch.Tensor]:
        """(probabilities [B, C, Hb, Wb], logits) of the BEV being matched."""
        if self.bev is None:
            p = batch["bev_target"].float()
            pc = p.clamp(EPS, 1 - EPS)
            return p, torch.log(pc) - torch.log1p(-pc)
        _, logits = self.bev(batch)
        return torch.sigmoid(logits.float()), logits

    def check_batch(self, batch: dict[str, torch.Tensor]) -> None:
        """Refuse a batch that does not fit the search (``holo.data.batch``: the contract)."""
        if self.bev is None:
            g, b = self.map_grid, self.bev_grid
            keys = ("map", "bev_target", "sensor2ego_trans") if self.occlusion else ("map", "bev_target")
            check_batch(batch, keys, Hm=g.height, Wm=g.width, Hb=b.height, Wb=b.width, C=self.n_classes)
        else:
            check_inputs(batch, self.bev, self.bev_grid, self.map_grid)

    def scores(
        self,
        bev_prob: torch.Tensor,
        q: torch.Tensor,
        prior_yaw: torch.Tensor | None = None,
        footprint: torch.Tensor | None = None,
    ) -> torch.Tensor:
        """LLR of every candidate: [B, n_yaw, 2r+1, 2r+1] (rows: shift in v, columns: in u); -inf outside
        the support (``prior_yaw`` [B] orients a box). ``q`` [B, R, C, Hm, Wm] from ``map_probabilities``;
        ``footprint`` [B, Hb, Wb] the BEV pixels seen (None: all)."""
        pi = torch.tensor(
            [[cm.marginal for cm in models] for models in self.ring_models], dtype=q.dtype, device=q.device
        )[None, :, :, None, None]
        qc = q.clamp(EPS, 1 - EPS)
        a = torch.log(qc) - torch.log1p(-qc) - (torch.log(pi) - torch.log1p(-pi))
        b = (torch.log1p(-qc) - torch.log1p(-pi)).sum(2, keepdim=True)
        # Per ring, BEV channels p_1..p_C, footprint against A_1..A_C, Σ B: the
        # footprint multiplies p in the resampling (zero padding), so one grid_sample gives p * fp and fp.
        return self.mask(
            self.correlate(self._prefilter(bev_prob, footprint), torch.cat([a, b], 2).flatten(1, 2)),
            prior_yaw,
        )

    def posterior_nll(
        self,
        bev_prob: torch.Tensor,
        map_input: torch.Tensor,
        pose_gt_tile: torch.Tensor,
        temperature: float,
        prior_yaw: torch.Tensor | None = None,
    ) -> torch.Tensor:
        """Mean NLL of the true poses' cells under the search's posterior softmax(LLR / temperature) over
        all candidates; differentiable in ``bev_prob`` (``train.stage=search`` trains the BEV with it)."""
        if not temperature > 0:
            raise InputError(f"loss.search_temperature must be > 0, got {temperature}")
        with torch.autocast(device_type=map_input.device.type, enabled=False):
            q = self.map_probabilities(map_input)
            llr = self.scores(bev_prob.float(), q, prior_yaw) / temperature
            return volume_nll(torch.log_softmax(llr.flatten(1), 1).view_as(llr), self, pose_gt_tile)

    @torch.no_grad()
    def search(
        self,
        bev_prob: torch.Tensor,
        map_input: torch.Tensor,
        prior_yaw: torch.Tensor | None = None,
        footprint: torch.Tensor | None = None,
    ) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
        """BEV probabilities [B, C, Hb, Wb], map input [B, C, Hm, Wm], the prior's world yaw [B] (None:
        the disk support) and the BEV pixels seen [B, Hb, Wb] (None: all) -> (relative pose [B, 3],
        LLR [B], margin [B]); see ``refine``. Non-differentiable; also the coarse stage of HOLO
        (``model.coarse``)."""
        return self.refine(self.search_scores(bev_prob, map_input, prior_yaw, footprint))

    @torch.no_grad()
    def search_scores(
        self,
        bev_prob: torch.Tensor,
        map_input: torch.Tensor,
        prior_yaw: torch.Tensor | None = None,
        footprint: torch.Tensor | None = None,
    ) -> torch.Tensor:
        """The LLR of every candidate that ``search`` picks from: [B, n_yaw, 2r+1, 2r+1], -inf outside
        the support (the pose volume that ``holo.inference.sequence`` fuses over keyframes)."""
        with torch.autocast(device_type=map_input.device.type, enabled=False):
            q = self.map_probabilities(map_input)
            return self.scores(bev_prob.float(), q, prior_yaw, footprint)

    def map_logits(self, map_input: torch.Tensor) -> torch.Tensor:
        """[B, C, Hm, Wm] logits of the search's belief P(class | map) (nearest ring), for the map IoU."""
        q = self.map_probabilities(map_input)[:, 0].clamp(EPS, 1 - EPS)
        return torch.log(q) - torch.log1p(-q)

    def estimate(self, pose: torch.Tensor, score: torch.Tensor) -> dict[str, list[torch.Tensor]]:
        """A searched relative pose [B, 3] and its LLR [B] -> the model's output lists (one estimate:
        pose, homography, corners; valid where a candidate was scored)."""
        out = stack_states([pose_state(pose, self.bev_grid, self.map_grid)])
        out["valid"] = [torch.isfinite(score)]
        return out

    def footprint(self, batch: dict[str, torch.Tensor]) -> torch.Tensor | None:
        """[B, Hb, Wb] the oracle BEV's pixels that some camera sees past the true buildings
        (``occlusion``), else None (all seen)."""
        if not self.occlusion:
            return None
        occluders = batch["bev_target"][:, 1] > 0.5
        return camera_visibility(occluders, batch["sensor2ego_trans"][..., :2], self.bev_grid)

    def stage_names(self) -> list[str]:
        return ["exhaustive search"]

    def describe(self) -> str:
        return f"{'oracle' if self.bev is None else 'camera'} BEV + exhaustive search"

    def bev_network(self) -> nn.Module | None:
        return self.bev

    def exhaustive_search(self) -> TemplateMatcher:
        return self

    def estimate_volume(self) -> PoseVolume:
        return self

    def graph_kind(self) -> str:
        if self.bev is None:
            raise InputError(
                "an oracle template matcher has no network to export (its input is the BEV masks)"
            )
        return "bev"

    def latency_stages(self, batch: dict) -> dict[str, Callable[[], Any]]:
        prob, _ = self.bev_probabilities(batch)
        stages = {} if self.bev is None else self.bev.latency_stages(batch)
        stages["exhaustive search"] = lambda: self.search(prob, batch["map"], batch_prior_yaw(batch))
        return stages | {"whole model": lambda: self(batch)}

    def forward(self, batch: dict[str, torch.Tensor]) -> dict[str, Any]:
        self.check_batch(batch)
        bev_prob, bev_logits = self.bev_probabilities(batch)
        volume = self.search_scores(bev_prob, batch["map"], batch_prior_yaw(batch), self.footprint(batch))
        return {**self.pick(volume), "bev_logits": bev_logits, "map_logits": self.map_logits(batch["map"])}

    def pick(self, volume: torch.Tensor) -> dict[str, Any]:
        pose, best, margin = self.refine(volume)
        return {
            **self.estimate(pose, best),
            "pose_volume": volume,
            "search_score": best,
            "search_margin": margin,
            "confidence": margin_confidence(margin),
        }


def margin_confidence(margin: torch.Tensor) -> torch.Tensor:
    """A search's LLR margin over the best candidate 3 cells away -> a confidence in [0, 1] (monotone:
    rank correlations are what evaluations read); no competitor at all counts as certain."""
    return torch.where(torch.isinf(margin), torch.ones_like(margin), margin / (margin + 100.0))


def build_template(
    cfg: DictConfig,
    bev_grid: GridSpec,
    map_grid: GridSpec,
    section: str = "model.template",
    bev: nn.Module | None = None,
) -> TemplateMatcher:
    """The template matcher of ``cfg`` (keys under ``section``, ``data.noise_*``) matching the sigmoid of
    ``bev``'s logits, or without ``bev`` the BEV probabilities it is given (the oracle's masks, or HOLO's
    coarse stage, whose caller supplies them to ``search``)."""
    t = OmegaConf.select(cfg, section)
    names = map_classes(cfg)[2:]
    return TemplateMatcher(
        bev_grid,
        map_grid,
        cfg.data.noise_m,
        cfg.data.noise_deg,
        road=class_model_from_config(t.road),
        building=class_model_from_config(t.building),
        features={name: class_model_from_config(t[name]) for name in names},
        rings_m=tuple(t.rings_m),
        yaw_step_deg=t.yaw_step_deg,
        yaw_margin_deg=t.yaw_margin_deg,
        translation_margin_m=t.translation_margin_m,
        yaw_chunk=t.yaw_chunk,
        bev=bev,
        visible_m=t.visible_m,
        support=t.support,
        occlusion=bool(t.occlusion) if "occlusion" in t else TemplateSection.occlusion,
    )
