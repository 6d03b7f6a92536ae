"""The Lightning module of HOLO: the paper's recipe (AdamW + OneCycle), losses, validation metrics."""

from __future__ import annotations

import logging
import math

import lightning as L
import torch
from omegaconf import DictConfig, OmegaConf

from holo.config import from_container, map_classes
from holo.errors import HoloError, InputError
from holo.inference import build_from_config
from holo.metrics.evaluation import EvalAccumulator
from holo.models import build_loss
from holo.models.pose_volume import batch_prior_yaw

log = logging.getLogger(__name__)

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
        self.val_acc = EvalAccumulator(classes=map_classes(self.cfg))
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
            log.warning(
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
        self.val_acc = EvalAccumulator(classes=map_classes(self.cfg))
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
