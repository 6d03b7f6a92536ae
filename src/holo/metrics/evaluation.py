"""What an evaluation accumulates over batches: localization metrics per stage, of the prior and of
the search before refinement, segmentation IoU (also by range), the confidence and spread against the
errors, and the final errors by how much the BEV changes along the heading. ``holo eval`` and the
Lightning module's validation both fill one ``EvalAccumulator``."""

from __future__ import annotations

import numpy as np
import torch

from holo.inference.poses import confidence_from_iterates, world_poses
from holo.metrics.localization import CHANGE_BANDS_PCT, LocalizationMetrics, floor_for_coverage, stratified
from holo.metrics.segmentation import ALONG_HEADING_SHIFT_M, IoUAccumulator, RangeIoU, along_heading_change

#: Channels of the BEV and map segmentation targets and logits of the paper's map.
BEV_CLASSES = ("road", "building")


class EvalAccumulator:
    """Per-iteration localization metrics and segmentation IoU over an evaluation."""

    def __init__(self, bev_mpp: float | None = None, classes: tuple[str, ...] = BEV_CLASSES) -> None:
        """``bev_mpp`` (the BEV grid's metres per pixel) adds the BEV IoU in bands of range and the final
        estimate split by how much each true BEV changes along the heading (``along_heading_change``).
        ``classes``: the targets' channels (``map.classes``)."""
        self.classes = tuple(classes)
        self.per_iteration: list[LocalizationMetrics] = []
        self.bev_iou = IoUAccumulator(self.classes)
        self.bev_iou_by_range = RangeIoU(self.classes, bev_mpp) if bev_mpp else None
        self.map_iou = IoUAccumulator(self.classes)
        self.confidence: list[np.ndarray] = []
        self.prior = LocalizationMetrics()  # the priors themselves: what localization has to beat
        self.coarse = LocalizationMetrics()  # coarse-to-fine: the exhaustive stage alone
        self.single_frame = LocalizationMetrics()  # sequential localization: each keyframe alone
        self.bev_mpp = bev_mpp
        self.change_pct: list[np.ndarray] = []  # per sample: along_heading_change of the BEV target
        self.position_std: list[np.ndarray] = []  # per sample: [2] posterior std along / across (m)

    def update(self, out: dict, batch: dict) -> None:
        if not self.per_iteration:
            self.per_iteration = [LocalizationMetrics() for _ in out["pose_tile"]]
        self.prior.update(batch["pose_prior"], batch["pose_gt"])
        if "coarse_pose_tile" in out:
            self.coarse.update(
                world_poses(batch["pose_prior"], out["coarse_pose_tile"].detach()), batch["pose_gt"]
            )
        world = [world_poses(batch["pose_prior"], pose.detach()) for pose in out["pose_tile"]]
        for acc, pose in zip(self.per_iteration, world, strict=True):
            acc.update(pose, batch["pose_gt"])
        self.confidence.append(confidence_from_iterates(torch.stack(world, 1).cpu().numpy()))
        if self.bev_mpp and round(ALONG_HEADING_SHIFT_M / self.bev_mpp) < batch["bev_target"].shape[-2]:
            change = along_heading_change(batch["bev_target"], self.bev_mpp)
            self.change_pct.append(change.double().cpu().numpy())
        if "position_std_m" in out:
            self.position_std.append(out["position_std_m"].double().cpu().numpy())
        bev_prob = torch.sigmoid(out["bev_logits"].float())
        self.bev_iou.update(bev_prob, batch["bev_target"])
        if self.bev_iou_by_range is not None:
            self.bev_iou_by_range.update(bev_prob, batch["bev_target"])
        self.map_iou.update(torch.sigmoid(out["map_logits"].float()), batch["map_target"])

    def _confidence_correlation(self) -> float:
        """Spearman rank correlation of the confidence with the final position error (negative: useful)."""
        from scipy.stats import spearmanr

        conf = np.concatenate(self.confidence) if self.confidence else np.zeros(0)
        err = self.per_iteration[-1].values("position_m") if self.per_iteration else np.zeros(0)
        if len(conf) < 3 or len(conf) != len(err) or not np.isfinite(conf).all():
            return float("nan")
        return float(spearmanr(conf, err).statistic)

    def _uncertainty(self) -> dict:
        """How the posterior's spread (``position_std_m``) matches the final errors along and across the
        heading: the median spread, the share of errors within two standard deviations (95 % for a
        Gaussian posterior that is calibrated) and the Spearman rank correlation of spread and error."""
        from scipy.stats import spearmanr

        std, final = np.concatenate(self.position_std), self.per_iteration[-1]
        out: dict = {}
        for k, (axis, err) in enumerate((("along", "longitudinal_m"), ("across", "lateral_m"))):
            e, s = final.values(err), std[:, k]
            ok = np.isfinite(s)
            rho = spearmanr(s[ok], e[ok]).statistic if ok.sum() >= 3 else float("nan")
            out[axis] = {
                "median_std_m": float(np.median(s[ok])) if ok.any() else float("nan"),
                "within_2_std_pct": 100.0 * float((e[ok] < 2 * s[ok]).mean()) if ok.any() else float("nan"),
                "spearman": float(rho),
                # The extra systematic floor (added in quadrature) under which 2 std would hold 95 %.
                "extra_floor_for_95_pct_m": floor_for_coverage(e, s),
            }
        return out

    def merged(self) -> EvalAccumulator:
        """Samples and counts of all processes (torch.distributed), or this one alone."""
        if not (torch.distributed.is_available() and torch.distributed.is_initialized()):
            return self
        m = EvalAccumulator(self.bev_iou_by_range.mpp if self.bev_iou_by_range else None, self.classes)
        m.per_iteration = [acc.sync() for acc in self.per_iteration]
        m.prior = self.prior.sync()
        m.coarse = self.coarse.sync()
        gathered: list = [None] * torch.distributed.get_world_size()
        torch.distributed.all_gather_object(gathered, (self.confidence, self.change_pct, self.position_std))
        m.confidence = [c for conf, _, _ in gathered for c in conf]
        m.change_pct = [c for _, change, _ in gathered for c in change]
        m.position_std = [s for _, _, std in gathered for s in std]
        pairs = [(self.bev_iou, m.bev_iou), (self.map_iou, m.map_iou)]
        if self.bev_iou_by_range is not None:
            pairs += zip(self.bev_iou_by_range.bands, m.bev_iou_by_range.bands, strict=True)
        for mine, theirs in pairs:
            counts = torch.tensor([mine.intersection, mine.union], dtype=torch.float64)
            torch.distributed.all_reduce(counts)
            theirs.intersection, theirs.union = counts[0].long().numpy(), counts[1].long().numpy()
        return m

    def report(self) -> dict:
        """The evaluation JSON: final-iteration metrics, per-iteration metrics, IoU (percent)."""
        per_it = [acc.compute() for acc in self.per_iteration]
        final = dict(per_it[-1]) if per_it else {"n": 0}
        bev, mp = self.bev_iou.compute(), self.map_iou.compute()
        final["per_iteration"] = per_it
        final["prior"] = self.prior.compute()
        if self.coarse.compute().get("n"):
            final["coarse"] = self.coarse.compute()
        final["confidence_vs_error"] = self._confidence_correlation()
        final["iou"] = {f"bev_{c}": bev[c] for c in self.classes} | {f"map_{c}": mp[c] for c in self.classes}
        if self.bev_iou_by_range is not None:
            final["bev_iou_by_range_m"] = self.bev_iou_by_range.compute()
        if per_it and self.position_std:
            final["uncertainty"] = self._uncertainty()
        if per_it and self.change_pct:
            final["by_along_heading_change_pct"] = stratified(
                self.per_iteration[-1], np.concatenate(self.change_pct), CHANGE_BANDS_PCT
            )
        return final
