"""HOLO's training loss (paper, Sec. 3.6): semantic BCE on BEV and map plus per-iteration pose terms.

    L = λ_sem (BCE_bev + BCE_map) + Σ_i γ^(N-i-1) (λ_trans ||t̂_i - t||² + λ_ori |wrap(θ̂_i - θ)|
                                                  + λ_corner mean_k ||ĉ_ik - c_k||)

with the paper's weights λ_sem = 1000, λ_trans = 1, λ_ori = 10 and γ = 0.85 (HC-Net's iteration
weighting). Translation is in metres and the yaw error in **degrees** (as in the authors' public
loss: in radians the yaw term would be 57x weaker and, under gradient clipping, training follows the
translation alone), both in the tile frame. ``semantic_terms`` selects which BCE terms count (the
paper's loss ablation drops the map term, then both); both are always logged.

The corner term is holo's addition (IHN's gamma-weighted 4-corner loss, not in the paper; weight
λ_corner, 0 = the paper's loss): the pose supervises 3 of the homography's 8 degrees of freedom, and
without it the predicted BEV footprint shrinks over the iterations, so later lookups sample the
correlation in the wrong places. ``c_k`` are the true BEV corners in map-tile pixels (``corners_gt``).

For the local-search readout (``model.estimator.readout: search``) each iteration adds λ_readout
times the cross-entropy of its candidates' softmax against a target that puts a Gaussian on the true
pose, one candidate spacing wide (``readout_nll``): the pose terms pass only through the winning mode,
this one tells the search which mode to pick. An iteration whose candidates do not reach the truth
(beyond three spacings of every one) adds nothing for that sample.

For an exhaustive matcher (``model.name: orienternet``) the pose term is instead λ_nll times the
negative log-likelihood of the true pose's cell in its pose volume (``out['nll']``), as in OrienterNet;
λ_nll = 100 (holo's choice, unmeasured) puts it on the scale of the weighted BCE terms.
"""

from __future__ import annotations

import math
from typing import Any

import torch
import torch.nn.functional as F
from omegaconf import DictConfig
from torch import nn

from holo.config import map_classes
from holo.config.schema import LossSection
from holo.errors import InputError
from holo.geometry import angle_diff

TRANSLATION_NORMS = ("squared", "euclidean")
SEMANTIC_TERMS = ("bev", "map")


class HoloLoss(nn.Module):
    """``loss(output, batch) -> (total, terms)``; terms are detached scalars named for logging."""

    def __init__(
        self,
        lambda_sem: float = LossSection.lambda_sem,
        lambda_trans: float = LossSection.lambda_trans,
        lambda_ori: float = LossSection.lambda_ori,
        gamma: float = LossSection.gamma,
        pos_weight: float | list[float] = LossSection.pos_weight,
        translation_norm: str = LossSection.translation_norm,
        semantic_terms: tuple[str, ...] = SEMANTIC_TERMS,
        lambda_corner: float = LossSection.lambda_corner,
        lambda_nll: float = LossSection.lambda_nll,
        lambda_readout: float = LossSection.lambda_readout,
        lambda_search: float = LossSection.lambda_search,
        search_temperature: float = LossSection.search_temperature,
    ) -> None:
        super().__init__()
        unknown = set(semantic_terms) - set(SEMANTIC_TERMS)
        if unknown:
            raise ValueError(
                f"loss.semantic_terms must be a subset of {SEMANTIC_TERMS}, got {list(semantic_terms)}"
            )
        self.semantic_terms = tuple(semantic_terms)
        if translation_norm not in TRANSLATION_NORMS:
            raise ValueError(
                f"loss.translation_norm must be one of {TRANSLATION_NORMS}, got {translation_norm!r}"
            )
        self.lambda_sem, self.lambda_trans, self.lambda_ori, self.gamma = (
            lambda_sem,
            lambda_trans,
            lambda_ori,
            gamma,
        )
        self.translation_norm = translation_norm
        if not lambda_corner >= 0:
            raise ValueError(f"loss.lambda_corner must be >= 0, got {lambda_corner}")
        self.lambda_corner = lambda_corner
        if not lambda_nll > 0:
            raise ValueError(f"loss.lambda_nll must be > 0, got {lambda_nll}")
        self.lambda_nll = lambda_nll
        if not lambda_readout >= 0:
            raise ValueError(f"loss.lambda_readout must be >= 0, got {lambda_readout}")
        self.lambda_readout = lambda_readout
        if not (lambda_search > 0 and search_temperature > 0):
            raise ValueError(
                "loss.lambda_search and loss.search_temperature must be > 0, got "
                f"{lambda_search} and {search_temperature}"
            )
        # train.stage=search: the weight and temperature of the search posterior's NLL.
        self.lambda_search, self.search_temperature = lambda_search, search_temperature
        # One positive weight for every class, or one per class (the channels of [B, C, H, W] rasters).
        w = torch.tensor(pos_weight, dtype=torch.float32)
        self.register_buffer("pos_weight", w if w.dim() == 0 else w[:, None, None], persistent=False)

    def bce(self, logits: torch.Tensor, target: torch.Tensor) -> torch.Tensor:
        if self.pos_weight.dim() and logits.shape[-3] != len(self.pos_weight):
            raise InputError(
                f"loss: {len(self.pos_weight)} class positive weights for {logits.shape[-3]} classes"
            )
        return F.binary_cross_entropy_with_logits(logits.float(), target.float(), pos_weight=self.pos_weight)

    def forward(
        self, out: dict[str, Any], batch: dict[str, torch.Tensor]
    ) -> tuple[torch.Tensor, dict[str, torch.Tensor]]:
        gt = batch["pose_gt_tile"].float()
        terms: dict[str, torch.Tensor] = {}
        bce_bev, bce_map = (
            self.bce(out["bev_logits"], batch["bev_target"]),
            self.bce(out["map_logits"], batch["map_target"]),
        )
        sem = {"bev": bce_bev, "map": bce_map}
        total = self.lambda_sem * sum((sem[k] for k in self.semantic_terms), bce_bev.new_zeros(()))
        terms["bce_bev"], terms["bce_map"] = bce_bev, bce_map
        n = len(out["pose_tile"])
        pose_loss = total.new_zeros(())
        use_corners = self.lambda_corner > 0 and "corners" in out
        if use_corners and "corners_gt" not in batch:
            raise InputError("loss.lambda_corner > 0 needs batch['corners_gt'] [B, 4, 2] (map-tile pixels)")
        for i, pose in enumerate(out["pose_tile"]):
            err_xy = (pose[:, :2].float() - gt[:, :2]).norm(dim=-1)
            err_yaw_deg = angle_diff(pose[:, 2].float(), gt[:, 2]).abs() * (180.0 / math.pi)
            trans = err_xy.square() if self.translation_norm == "squared" else err_xy
            w = self.gamma ** (n - i - 1)
            step = self.lambda_trans * trans.mean() + self.lambda_ori * err_yaw_deg.mean()
            if use_corners:
                corner_err = (out["corners"][i].float() - batch["corners_gt"].float()).norm(dim=-1).mean()
                step = step + self.lambda_corner * corner_err
                terms[f"corner_err_px/{i}"] = corner_err
            if "readout_logits" in out and self.lambda_readout > 0:
                nll = readout_nll(
                    out["readout_logits"][i], out["readout_poses"][i], out["readout_spacing"][i], gt
                )
                step = step + self.lambda_readout * nll
                terms[f"readout_nll/{i}"] = nll
            pose_loss = pose_loss + w * step
            terms[f"pos_err_m/{i}"] = err_xy.mean()
            terms[f"yaw_err_deg/{i}"] = err_yaw_deg.mean()
        if "nll" in out:
            # A matcher's pose volume (model.name=orienternet): its likelihood of the true pose is the
            # pose term; the errors of its (non-differentiable) argmax are only logged.
            pose_loss = self.lambda_nll * out["nll"]
            terms["nll"] = out["nll"]
        terms["pose"] = pose_loss
        total = total + pose_loss
        terms["total"] = total
        return total, {k: v.detach() for k, v in terms.items()}


def readout_nll(
    logits: torch.Tensor, poses: torch.Tensor, spacing: torch.Tensor, gt: torch.Tensor
) -> torch.Tensor:
    """Cross-entropy of candidates' logits [B, K] against a Gaussian on the true pose gt [B, 3]: each
    candidate pose [B, K, 3] (tile frame) weighs exp(-d^2 / 2) with d its distance to the truth in
    units of its own spacing [B?, K, 2] (metres, radians). Samples whose every candidate lies beyond
    three spacings of the truth are left out (0 when none is left)."""
    sp = spacing.expand(poses.shape[0], -1, -1).float()
    d_xy = (poses[..., :2].float() - gt[:, None, :2]).norm(dim=-1) / sp[..., 0]
    d_yaw = angle_diff(poses[..., 2].float(), gt[:, None, 2]) / sp[..., 1]
    d2 = d_xy.square() + d_yaw.square()
    reached = d2.amin(1) <= 9.0
    if not reached.any():
        return logits.new_zeros(()).float()
    q = torch.softmax(-0.5 * d2[reached], 1)
    logp = torch.log_softmax(logits[reached].float(), 1)
    return -(q * logp).sum(1).mean()


def build_loss(cfg: DictConfig) -> HoloLoss:
    """The loss described by the ``loss`` section of ``cfg``."""
    c = cfg.loss
    classes = map_classes(cfg)
    per_class = dict(c.get("class_pos_weight") or {})
    unknown = sorted(set(per_class) - set(classes))
    if unknown:
        raise InputError(
            f"config field 'loss.class_pos_weight' names {unknown}, not in map.classes {classes}"
        )
    pos_weight = (
        [float(per_class.get(k, c.pos_weight)) for k in classes] if per_class else float(c.pos_weight)
    )
    try:
        return HoloLoss(
            lambda_sem=float(c.lambda_sem),
            lambda_trans=float(c.lambda_trans),
            lambda_ori=float(c.lambda_ori),
            gamma=float(c.gamma),
            pos_weight=pos_weight,
            translation_norm=c.translation_norm,
            semantic_terms=tuple(c.semantic_terms),
            lambda_corner=c.lambda_corner,
            lambda_nll=c.lambda_nll,
            lambda_readout=float(c.lambda_readout),
            lambda_search=float(c.lambda_search),
            search_temperature=float(c.search_temperature),
        )
    except ValueError as exc:
        raise InputError(f"config: {exc}") from exc
