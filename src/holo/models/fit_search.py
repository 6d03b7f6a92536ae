"""Fitting the search's class models (``holo fit-coarse``): P(BEV class | map band) by maximum
likelihood, from the BEV a model sees projected into the tile at the true pose."""

from __future__ import annotations

from collections.abc import Iterable

import torch
import torch.nn.functional as F

from holo.geometry import apply_homography
from holo.models.class_model import ClassModel
from holo.models.template import TemplateMatcher

#: Fitted probabilities are kept inside this range: a class seen in no band still gets a finite LLR.
PROB_RANGE = (0.001, 0.999)


@torch.no_grad()
def fit_class_models(
    matcher: TemplateMatcher, batches: Iterable[dict[str, torch.Tensor]]
) -> dict[str, tuple[ClassModel, ...]]:
    """Maximum-likelihood ``probs`` and ``marginal`` of every map class for ``matcher``'s bands, one
    model per range ring: ``{class name: models}`` in the matcher's class order.

    Each batch needs ``map``, ``H_gt`` and ``bev_target`` (oracle) or the BEV model's inputs: the BEV is
    projected into the tile at the true pose and its probability averaged per band over each ring
    (over the pixels seen, with ``occlusion``).
    """
    n_rings, n_cls = len(matcher.ring_models), matcher.n_classes
    n_levels = [len(cm.bands_m) + 1 for cm in matcher.classes]
    hits = [[torch.zeros(n, dtype=torch.float64) for n in n_levels] for _ in range(n_rings)]
    count = [[torch.zeros(n, dtype=torch.float64) for n in n_levels] for _ in range(n_rings)]
    g = matcher.map_grid
    for batch in batches:
        src = matcher._prefilter(matcher.bev_probabilities(batch)[0], matcher.footprint(batch))
        uv = g.pixel_centers(torch.float64).reshape(1, -1, 2)
        bev_uv = apply_homography(torch.linalg.inv(batch["H_gt"].double()), uv.expand(src.shape[0], -1, -1))
        b = matcher.bev_grid
        norm = torch.stack([2 * bev_uv[..., 0] / b.width - 1, 2 * bev_uv[..., 1] / b.height - 1], -1)
        vals = F.grid_sample(src, norm.view(-1, g.height, g.width, 2).float(), align_corners=False).double()
        level = matcher.band_levels(batch["map"])
        step = n_cls + 1
        for r in range(n_rings):
            p, fp = vals[:, step * r : step * r + n_cls], vals[:, step * r + n_cls]
            for c in range(n_cls):
                # p is probability x footprint already (zeros outside the ring); fp weighs partial cells.
                flat = level[:, c].flatten()
                hits[r][c] += torch.bincount(flat, p[:, c].flatten(), n_levels[c])
                count[r][c] += torch.bincount(flat, fp.flatten(), n_levels[c])
    fitted: dict[str, list[ClassModel]] = {name: [] for name in matcher.class_names}
    lo, hi = PROB_RANGE
    for r in range(n_rings):
        for c, (name, cm) in enumerate(zip(matcher.class_names, matcher.classes, strict=True)):
            probs = (hits[r][c] / count[r][c].clamp(min=1e-9)).clamp(lo, hi)
            marginal = float((hits[r][c].sum() / count[r][c].sum().clamp(min=1e-9)).clamp(lo, hi))
            fitted[name].append(
                ClassModel(cm.bands_m, tuple(round(float(v), 3) for v in probs), round(marginal, 3))
            )
    return {name: tuple(models) for name, models in fitted.items()}
