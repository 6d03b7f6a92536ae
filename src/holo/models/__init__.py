"""HOLO's network, its variants (HOLO-CA, direct pose head, oracle BEV) and its loss (docs/model.md)."""

from holo.models.holo import HOLO, build_model
from holo.models.losses import HoloLoss, build_loss

__all__ = ["HOLO", "HoloLoss", "build_loss", "build_model"]
