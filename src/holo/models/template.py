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
buildings: inside or near a footprint). The best candidate is refined to sub-pixel and sub-step by
parabolas through its neighbours. Outputs follow docs/model.md (one iteration); see docs/model.md,
"Template matcher", for the config keys.
"""

from __future__ import annotations

import itertools
import math
from collections.abc import Iterable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import torch
import torch.nn.functional as F
from omegaconf import DictConfig, OmegaConf
from torch import nn

from holo.config import grids
from holo.config.schema import ClassModelSection, SearchSection, TemplateSection
from holo.data.batch import check_batch
from holo.errors import InputError
from holo.files import read_checkpoint
from holo.geometry import GridSpec, apply_homography
from holo.geometry.visibility import camera_visibility
from holo.models.bev import build_bev, check_inputs
from holo.models.estimator import stack_states
from holo.models.homography_head import pose_state
from holo.models.pose_volume import PoseVolume, batch_prior_yaw, volume_nll

#: Clamp of probabilities before logs, so 0/1 oracle masks give finite logits.
EPS = 1e-4


@dataclass(frozen=True)
class ClassModel:
    """P(BEV class | map) as a step function of the distance to the map's pixels of that class.

    ``probs[k]`` holds where the distance to the nearest map pixel is at most ``bands_m[k]`` (and more
    than the previous band); ``probs[-1]`` beyond the last band. ``marginal`` is π, the null model.
    """

    bands_m: tuple[float, ...]
    probs: tuple[float, ...]
    marginal: float

    def as_config(self) -> dict:
        """The config section (``model.template.road`` etc.) that ``_class_model`` reads back."""
        return {"bands_m": list(self.bands_m), "probs": list(self.probs), "marginal": self.marginal}

    def __post_init__(self) -> None:
        if len(self.probs) != len(self.bands_m) + 1:
            raise InputError(
                f"template class model: {len(self.bands_m)} bands need {len(self.bands_m) + 1} probs"
            )
        if any(b < 0 for b in self.bands_m) or list(self.bands_m) != sorted(self.bands_m):
            raise InputError(f"template class model: bands_m must be increasing and >= 0, got {self.bands_m}")
        if not all(0.0 < p < 1.0 for p in (*self.probs, self.marginal)):
            raise InputError("template class model: probs and marginal must lie in (0, 1)")


def _schema_model(section: ClassModelSection) -> ClassModel:
    return ClassModel(tuple(section.bands_m), tuple(section.probs), float(section.marginal))


#: The schema's class models (``holo.config.schema.SearchSection``), for the Python API's defaults.
DEFAULT_ROAD = _schema_model(SearchSection().road)
DEFAULT_BUILDING = _schema_model(SearchSection().building)


def _disk_dilate(mask: torch.Tensor, radius_px: float) -> torch.Tensor:
    """[B, 1, H, W] 0/1 -> 1 where a mask pixel lies within ``radius_px`` (centre to centre)."""
    r = math.floor(radius_px)
    if r < 1:
        return mask
    d = torch.arange(-r, r + 1, dtype=mask.dtype, device=mask.device)
    kernel = ((d[:, None] ** 2 + d[None, :] ** 2) <= radius_px**2 + 1e-6).to(mask.dtype)
    return (F.conv2d(mask, kernel[None, None], padding=r) > 0.5).to(mask.dtype)


class TemplateMatcher(PoseVolume):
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
        per_ring = []
        for name, cm in (("road", road), ("building", building)):
            models = (cm,) * n_rings if isinstance(cm, ClassModel) else tuple(cm)
            if len(models) != n_rings:
                raise InputError(
                    f"model.template.{name}: {len(models)} class models for {n_rings} range rings (rings_m {list(rings_m)})"
                )
            if len({m.bands_m for m in models}) != 1:
                raise InputError(f"model.template.{name}: every range ring needs the same bands_m")
            per_ring.append(models)
        #: Class models (road, building) per range ring: a camera BEV blurs with the distance from the ego.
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

    def band_levels(self, map_input: torch.Tensor) -> torch.Tensor:
        """[B, 2, Hm, Wm] map input -> [B, 2, Hm, Wm] long: per class, the index of the pixel's band."""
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
        """[B, 2, Hm, Wm] map input -> q [B, R, 2, Hm, Wm]: P(BEV class | map) per tile pixel, for the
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
        """[B, 2, Hb, Wb] -> [B, 3R, Hb, Wb]: per range ring, the probabilities and the footprint inside
        it, box-filtered to the map resolution. ``footprint`` [B, Hb, Wb] (1: seen) defaults to all seen."""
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

    @torch.no_grad()
    def fit_class_models(
        self, batches: Iterable[dict[str, torch.Tensor]]
    ) -> tuple[tuple[ClassModel, ...], tuple[ClassModel, ...]]:
        """Maximum-likelihood ``probs`` and ``marginal`` of both classes for the current bands, one
        model per range ring: ``(road models, building models)``.

        Each batch needs ``map``, ``H_gt`` and ``bev_target`` (oracle) or the BEV model's inputs: the BEV is
        projected into the tile at the true pose and its probability averaged per band over each ring
        (over the pixels seen, with ``occlusion``).
        """
        n_rings = len(self.ring_models)
        n_levels = [len(cm.bands_m) + 1 for cm in self.classes]
        hits = [[torch.zeros(n, dtype=torch.float64) for n in n_levels] for _ in range(n_rings)]
        count = [[torch.zeros(n, dtype=torch.float64) for n in n_levels] for _ in range(n_rings)]
        g = self.map_grid
        for batch in batches:
            src = self._prefilter(self.bev_probabilities(batch)[0], self.footprint(batch))
            uv = g.pixel_centers(torch.float64).reshape(1, -1, 2)
            bev_uv = apply_homography(
                torch.linalg.inv(batch["H_gt"].double()), uv.expand(src.shape[0], -1, -1)
            )
            b = self.bev_grid
            norm = torch.stack([2 * bev_uv[..., 0] / b.width - 1, 2 * bev_uv[..., 1] / b.height - 1], -1)
            vals = F.grid_sample(
                src, norm.view(-1, g.height, g.width, 2).float(), align_corners=False
            ).double()
            level = self.band_levels(batch["map"][:, :2])
            for r in range(n_rings):
                p, fp = vals[:, 3 * r : 3 * r + 2], vals[:, 3 * r + 2]
                for c in range(2):
                    # p is probability x footprint already (zeros outside the ring); fp weighs partial cells.
                    flat = level[:, c].flatten()
                    hits[r][c] += torch.bincount(flat, p[:, c].flatten(), n_levels[c])
                    count[r][c] += torch.bincount(flat, fp.flatten(), n_levels[c])
        fitted: list[list[ClassModel]] = [[], []]
        for r in range(n_rings):
            for c, cm in enumerate(self.classes):
                probs = (hits[r][c] / count[r][c].clamp(min=1e-9)).clamp(0.01, 0.99)
                marginal = float((hits[r][c].sum() / count[r][c].sum().clamp(min=1e-9)).clamp(0.01, 0.99))
                fitted[c].append(
                    ClassModel(cm.bands_m, tuple(round(float(v), 3) for v in probs), round(marginal, 3))
                )
        return tuple(fitted[0]), tuple(fitted[1])

    def bev_probabilities(self, batch: dict[str, torch.Tensor]) -> tuple[torch.Tensor, torch.Tensor]:
        """(probabilities [B, 2, Hb, Wb], logits) of the BEV being matched."""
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
            check_batch(batch, keys, Hm=g.height, Wm=g.width, Hb=b.height, Wb=b.width)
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
        the support (``prior_yaw`` [B] orients a box). ``q`` [B, R, 2, Hm, Wm] from ``map_probabilities``;
        ``footprint`` [B, Hb, Wb] the BEV pixels seen (None: all)."""
        pi = torch.tensor(
            [[cm.marginal for cm in models] for models in self.ring_models], dtype=q.dtype, device=q.device
        )[None, :, :, None, None]
        qc = q.clamp(EPS, 1 - EPS)
        a = torch.log(qc) - torch.log1p(-qc) - (torch.log(pi) - torch.log1p(-pi))
        b = (torch.log1p(-qc) - torch.log1p(-pi)).sum(2, keepdim=True)
        # Per ring, BEV channels p_road, p_building, footprint against A_road, A_building, Σ B: the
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
            q = self.map_probabilities(map_input[:, :2])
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
        """BEV probabilities [B, 2, Hb, Wb], map input [B, 2, Hm, Wm], the prior's world yaw [B] (None:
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
            q = self.map_probabilities(map_input[:, :2])
            return self.scores(bev_prob.float(), q, prior_yaw, footprint)

    def map_logits(self, map_input: torch.Tensor) -> torch.Tensor:
        """[B, 2, Hm, Wm] logits of the search's belief P(class | map) (nearest ring), for the map IoU."""
        q = self.map_probabilities(map_input[:, :2])[:, 0].clamp(EPS, 1 - EPS)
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
        """What produced each entry of ``pose_tile``: the search alone."""
        return ["exhaustive search"]

    def describe(self) -> str:
        """The stages that run, in words."""
        return f"{'oracle' if self.bev is None else 'camera'} BEV + exhaustive search"

    def forward(self, batch: dict[str, torch.Tensor]) -> dict[str, Any]:
        self.check_batch(batch)
        bev_prob, bev_logits = self.bev_probabilities(batch)
        volume = self.search_scores(bev_prob, batch["map"], batch_prior_yaw(batch), self.footprint(batch))
        pose, best, margin = self.refine(volume)
        return {
            **self.estimate(pose, best),
            "pose_volume": volume,
            "bev_logits": bev_logits,
            "map_logits": self.map_logits(batch["map"]),
            "search_score": best,
            "search_margin": margin,
            "confidence": margin_confidence(margin),
        }


def margin_confidence(margin: torch.Tensor) -> torch.Tensor:
    """A search's LLR margin over the best candidate 3 cells away -> a confidence in [0, 1] (monotone:
    rank correlations are what evaluations read); no competitor at all counts as certain."""
    return torch.where(torch.isinf(margin), torch.ones_like(margin), margin / (margin + 100.0))


def _class_model(section: DictConfig) -> ClassModel | tuple[ClassModel, ...]:
    """A class model, or one per range ring where ``probs`` holds a row per ring (``marginal`` a list)."""
    bands = tuple(float(v) for v in section.bands_m)
    probs, marginal = section.probs, section.marginal
    if len(probs) and isinstance(probs[0], Iterable):
        if not isinstance(marginal, Iterable) or len(marginal) != len(probs):
            raise InputError("template class model: per-ring probs need one marginal per ring")
        return tuple(
            ClassModel(bands, tuple(float(v) for v in row), float(m))
            for row, m in zip(probs, marginal, strict=True)
        )
    return ClassModel(bands, tuple(float(v) for v in probs), float(marginal))


def class_models_config(models: tuple[ClassModel, ...]) -> dict:
    """The config section of per-ring class models (one model: its plain ``as_config``)."""
    if len(models) == 1:
        return models[0].as_config()
    return {
        "bands_m": list(models[0].bands_m),
        "probs": [list(m.probs) for m in models],
        "marginal": [m.marginal for m in models],
    }


def _load_bev(path: str, bev_grid: GridSpec, image_size: tuple[int, ...]) -> nn.Module:
    """The BEV perception part of a trained camera checkpoint, checked against this config's grid.

    Only the ``model.bev.*`` weights are loaded (into the BEV module built from the checkpoint's own
    config), so checkpoints whose pose estimator differs from today's code still serve.
    """
    if not Path(path).is_file():
        raise InputError(f"model.template.bev_checkpoint {path} does not exist")
    try:
        ckpt, saved = read_checkpoint(path)
    except InputError as exc:
        raise InputError(f"model.template.bev_checkpoint: {exc}") from exc
    state = ckpt["state_dict"]
    if saved.model.name == "template" or saved.model.bev_input != "camera":
        raise InputError(f"model.template.bev_checkpoint {path}: not a camera-BEV holo checkpoint")
    if grids(saved)[0] != bev_grid:
        raise InputError(
            f"model.template.bev_checkpoint {path}: BEV grid {grids(saved)[0]} differs from {bev_grid}"
        )
    bev = build_bev(saved)
    if tuple(bev.image_size) != tuple(image_size):
        raise InputError(
            f"model.template.bev_checkpoint {path}: image size {bev.image_size} differs from data.image_size {image_size}"
        )
    prefix = "model.bev."
    weights = {
        k[len(prefix) :]: v.float() if v.dtype == torch.float16 else v
        for k, v in state.items()
        if k.startswith(prefix)
    }
    try:
        bev.load_state_dict(weights)
    except RuntimeError as exc:
        raise InputError(f"model.template.bev_checkpoint {path}: BEV weights do not fit: {exc}") from exc
    for p in bev.parameters():
        p.requires_grad_(False)
    return bev.eval()


def build_template(
    cfg: DictConfig,
    bev_grid: GridSpec,
    map_grid: GridSpec,
    section: str = "model.template",
    oracle: bool = False,
) -> TemplateMatcher:
    """The template matcher of ``cfg`` (keys under ``section``, ``model.bev_input``, ``data.noise_*``).

    ``oracle=True`` builds the search alone, for a caller that supplies the BEV probabilities to
    ``search`` (HOLO's coarse stage): no BEV source is read or loaded.
    """
    t = OmegaConf.select(cfg, section)
    bev = None
    if not oracle:
        mode = cfg.model.bev_input
        ckpt = t.bev_checkpoint
        if mode not in ("camera", "oracle"):
            raise InputError(f"config field 'model.bev_input' is {mode!r}, expected 'camera' or 'oracle'")
        if (mode == "camera") != bool(ckpt):
            raise InputError(
                f"model.name=template: model.bev_input=camera needs {section}.bev_checkpoint, oracle takes none"
            )
        if ckpt:
            image_size = tuple(cfg.data.image_size)
            bev = _load_bev(str(ckpt), bev_grid, image_size)
    return TemplateMatcher(
        bev_grid,
        map_grid,
        cfg.data.noise_m,
        cfg.data.noise_deg,
        road=_class_model(t.road),
        building=_class_model(t.building),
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
