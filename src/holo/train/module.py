"""The Lightning module of HOLO: the paper's recipe (AdamW + OneCycle), losses, validation metrics."""

from __future__ import annotations

import math

import lightning as L
import numpy as np
import torch
from omegaconf import DictConfig, OmegaConf

from holo.config import from_container
from holo.errors import HoloError, InputError
from holo.inference import build_from_config, confidence_from_iterates, world_poses
from holo.metrics import (
    ALONG_HEADING_SHIFT_M,
    CHANGE_BANDS_PCT,
    IoUAccumulator,
    LocalizationMetrics,
    RangeIoU,
    along_heading_change,
    floor_for_coverage,
    stratified,
)
from holo.models import build_loss
from holo.models.pose_volume import batch_prior_yaw

#: bev: camera BEV segmentation only (a cheaper first stage); search: the camera BEV trained through the
#: exhaustive search (``model.coarse``), its BCE plus the search posterior's NLL of the true pose.
TRAIN_STAGES = ("full", "bev", "search")
#: The stages that train the camera BEV alone (the map encoder and estimator get no gradient).
BEV_STAGES = ("bev", "search")


def submodule(model: torch.nn.Module, name: str, key: str) -> torch.nn.Module:
    """``model``'s sub-module ``name`` (dotted for nested ones); an ``InputError`` naming the config
    ``key`` and the model's parts when there is none."""
    try:
        return model.get_submodule(str(name))
    except AttributeError:
        children = [n for n, _ in model.named_children()]
        raise InputError(f"{key}: the model has no sub-module {name!r} (it has {children})") from None


class NonFiniteLossError(HoloError):
    """The loss became NaN or infinite; names the step and the samples of the batch."""


#: Channels of the BEV and map segmentation targets and logits.
BEV_CLASSES = ("road", "building")


class EvalAccumulator:
    """Per-iteration localization metrics and segmentation IoU over an evaluation."""

    def __init__(self, bev_mpp: float | None = None) -> None:
        """``bev_mpp`` (the BEV grid's metres per pixel) adds the BEV IoU in bands of range and the final
        estimate split by how much each true BEV changes along the heading (``along_heading_change``)."""
        self.per_iteration: list[LocalizationMetrics] = []
        self.bev_iou = IoUAccumulator(BEV_CLASSES)
        self.bev_iou_by_range = RangeIoU(BEV_CLASSES, bev_mpp) if bev_mpp else None
        self.map_iou = IoUAccumulator(BEV_CLASSES)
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
        m = EvalAccumulator(self.bev_iou_by_range.mpp if self.bev_iou_by_range else None)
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
        final["iou"] = {
            "bev_road": bev["road"],
            "bev_building": bev["building"],
            "map_road": mp["road"],
            "map_building": mp["building"],
        }
        if self.bev_iou_by_range is not None:
            final["bev_iou_by_range_m"] = self.bev_iou_by_range.compute()
        if per_it and self.position_std:
            final["uncertainty"] = self._uncertainty()
        if per_it and self.change_pct:
            final["by_along_heading_change_pct"] = stratified(
                self.per_iteration[-1], np.concatenate(self.change_pct), CHANGE_BANDS_PCT
            )
        return final


class HoloModule(L.LightningModule):
    """Trains and validates a HOLO model from a full config (grid, data, model, loss, train)."""

    def __init__(self, cfg: DictConfig | dict, model: torch.nn.Module | None = None) -> None:
        """``model``: an already built (e.g. loaded) model for ``cfg``; built from ``cfg`` otherwise."""
        super().__init__()
        cfg = cfg if isinstance(cfg, DictConfig) else from_container(cfg, "HoloModule config")
        self.save_hyperparameters({"cfg": OmegaConf.to_container(cfg, resolve=True)})
        self.cfg = cfg
        self.model = build_from_config(cfg) if model is None else model
        self.loss = build_loss(cfg)
        self.stage = cfg.train.stage
        if self.stage not in TRAIN_STAGES:
            raise InputError(
                f"config field 'train.stage' is {self.stage!r}, expected one of {list(TRAIN_STAGES)}"
            )
        bev = self.model.bev_network()
        if self.stage in BEV_STAGES and (bev is None or bev.mode != "camera"):
            raise InputError(
                f"train.stage={self.stage} trains camera BEV perception: it needs model.bev_input=camera"
            )
        if self.stage == "search" and self.model.exhaustive_search() is None:
            raise InputError(
                "train.stage=search trains the BEV through the search: it needs model.coarse.enabled=true"
            )
        self.frozen = [submodule(self.model, name, "train.freeze") for name in cfg.train.freeze]
        for sub in self.frozen:
            # Lightning does not call train() when fitting starts, so eval mode is set here as well.
            sub.requires_grad_(False).eval()
        self.val_acc = EvalAccumulator()
        self.skipped: list[str] = []

    def train(self, mode: bool = True) -> HoloModule:
        # Frozen parts stay in eval mode: their batch-norm statistics are part of what is kept fixed.
        super().train(mode)
        for sub in self.frozen:
            sub.eval()
        return self

    def forward(self, batch: dict) -> dict:
        return self.model(batch)

    def training_step(self, batch: dict, batch_idx: int):
        self.skipped += batch.get("skipped", [])
        if "pose_gt" not in batch:  # every sample of the batch was skipped
            return None
        if self.stage in BEV_STAGES:
            # BEV segmentation alone: the pose terms (thousands, against ~300 for the weighted BCE)
            # would otherwise take most of the clipped gradient norm from the perception they share.
            _, bev_logits = self.model.bev_network()(batch)
            bce = self.loss.bce(bev_logits, batch["bev_target"])
            total = self.loss.lambda_sem * bce
            terms = {"bce_bev": bce.detach()}
            if self.stage == "search":
                # The search's class models stay fixed; the BEV learns to rank the true pose first.
                nll = self.model.exhaustive_search().posterior_nll(
                    torch.sigmoid(bev_logits.float()),
                    batch["map"],
                    batch["pose_gt_tile"],
                    self.loss.search_temperature,
                    batch_prior_yaw(batch),
                )
                total = total + self.loss.lambda_search * nll
                terms["search_nll"] = nll.detach()
            terms["total"] = total.detach()
        else:
            out = self.model(batch)
            total, terms = self.loss(out, batch)
        if not torch.isfinite(total):
            raise NonFiniteLossError(
                f"non-finite loss {float(total.detach())} at global step {self.global_step} (batch {batch_idx}, samples "
                f"{list(batch.get('token', []))}); terms: { {k: float(v) for k, v in terms.items()} }"
            )
        bs = batch["pose_gt"].shape[0]
        self.log_dict({f"train/{k}": v for k, v in terms.items()}, batch_size=bs)
        self.log("train/loss", total, prog_bar=True, batch_size=bs)
        if batch.get("n_skipped", 0):
            self.log("train/skipped", float(batch["n_skipped"]), reduce_fx="sum", batch_size=bs)
        return total

    def on_train_epoch_end(self) -> None:
        # Samples dropped by data.on_error=skip (this rank's batches), summarised once per epoch.
        if self.skipped:
            print(
                f"epoch {self.current_epoch}: skipped {len(self.skipped)} unreadable samples, "
                f"e.g. {self.skipped[:3]}"
            )
            self.skipped = []

    def validation_step(self, batch: dict, batch_idx: int) -> None:
        if "pose_gt" not in batch:
            return
        out = self.model(batch)
        total, _ = self.loss(out, batch)
        self.log("val/loss", total, batch_size=batch["pose_gt"].shape[0], sync_dist=True)
        self.val_acc.update(out, batch)

    def on_validation_epoch_end(self) -> None:
        if not self.val_acc.per_iteration:
            return
        rep = self.val_acc.merged().report()
        self.val_acc = EvalAccumulator()
        flat = {f"val/R@{k}m": v for k, v in rep["position_recall"].items()}
        flat |= {f"val/R@{k}deg": v for k, v in rep["orientation_recall"].items()}
        flat |= {"val/ape_m": rep["ape_m"], "val/aoe_deg": rep["aoe_deg"]}
        flat |= {f"val/iou_{k}": v for k, v in rep["iou"].items() if not math.isnan(v)}
        # Already merged across processes: log the same value everywhere, no further reduction.
        self.log_dict(flat, rank_zero_only=False, sync_dist=False)

    def configure_optimizers(self):
        t = self.cfg.train
        params = [p for p in self.parameters() if p.requires_grad]
        opt = torch.optim.AdamW(params, lr=float(t.lr), weight_decay=float(t.weight_decay))
        if t.scheduler == "constant":
            return opt
        sched = torch.optim.lr_scheduler.OneCycleLR(
            opt,
            max_lr=float(t.lr),
            total_steps=int(t.steps),
            pct_start=max(t.pct_start, 2.0 / t.steps),  # >= 1 warm-up step
            anneal_strategy=t.anneal_strategy,
            # The authors turn momentum cycling off; cycling would vary AdamW's beta1 over the run.
            cycle_momentum=t.cycle_momentum,
        )
        return {"optimizer": opt, "lr_scheduler": {"scheduler": sched, "interval": "step"}}
