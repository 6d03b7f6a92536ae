"""Fitting the search's class models (``holo fit-coarse``): P(BEV class | map band) by maximum
likelihood, from the BEV a model sees projected into the tile at the true pose."""

from __future__ import annotations

from collections.abc import Iterable

import torch
import torch.nn.functional as F

from holo.geometry import apply_homography
from holo.models.class_model import ClassModel
from holo.models.template import TemplateMatcher


@torch.no_grad()
def fit_class_models(
    matcher: TemplateMatcher, batches: Iterable[dict[str, torch.Tensor]]
) -> tuple[tuple[ClassModel, ...], tuple[ClassModel, ...]]:
    """Maximum-likelihood ``probs`` and ``marginal`` of both classes for ``matcher``'s bands, one
    model per range ring: ``(road models, building models)``.

    Each batch needs ``map``, ``H_gt`` and ``bev_target`` (oracle) or the BEV model's inputs: the BEV is
    projected into the tile at the true pose and its probability averaged per band over each ring
    (over the pixels seen, with ``occlusion``).
    """
    n_rings = len(matcher.ring_models)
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
        level = matcher.band_levels(batch["map"][:, :2])
        for r in range(n_rings):
            p, fp = vals[:, 3 * r : 3 * r + 2], vals[:, 3 * r + 2]
            for c in range(2):
                # p is probability x footprint already (zeros outside the ring); fp weighs partial cells.
                flat = level[:, c].flatten()
                hits[r][c] += torch.bincount(flat, p[:, c].flatten(), n_levels[c])
                count[r][c] += torch.bincount(flat, fp.flatten(), n_levels[c])
    fitted: list[list[ClassModel]] = [[], []]
    for r in range(n_rings):
        for c, cm in enumerate(matcher.classes):
            probs = (hits[r][c] / count[r][c].clamp(min=1e-9)).clamp(0.01, 0.99)
            marginal = float((hits[r][c].sum() / count[r][c].sum().clamp(min=1e-9)).clamp(0.01, 0.99))
            fitted[c].append(
                ClassModel(cm.bands_m, tuple(round(float(v), 3) for v in probs), round(marginal, 3))
            )
    return tuple(fitted[0]), tuple(fitted[1])
