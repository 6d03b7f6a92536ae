"""Segmentation IoU per class, accumulated as intersection and union counts."""

from __future__ import annotations

import itertools
import math
from dataclasses import dataclass, field

import numpy as np
import torch

from holo.metrics.localization import band_names


@dataclass
class IoUAccumulator:
    """Per-class IoU of binary masks ([B, C, H, W] logits or probabilities vs 0/1 targets)."""

    class_names: tuple[str, ...]
    threshold: float = 0.5
    intersection: np.ndarray = field(init=False)
    union: np.ndarray = field(init=False)

    def __post_init__(self) -> None:
        self.intersection = np.zeros(len(self.class_names), dtype=np.int64)
        self.union = np.zeros(len(self.class_names), dtype=np.int64)

    def update(self, prob: torch.Tensor, target: torch.Tensor, where: torch.Tensor | None = None) -> None:
        """Count a batch; ``where`` ([H, W] bool) restricts the counts to those pixels."""
        pred = prob.detach() > self.threshold
        tgt = target.detach() > 0.5
        if where is not None:
            pred, tgt = pred & where, tgt & where
        dims = [d for d in range(pred.ndim) if d != 1]
        self.intersection += (pred & tgt).sum(dims).cpu().numpy().astype(np.int64)
        self.union += (pred | tgt).sum(dims).cpu().numpy().astype(np.int64)

    def merge(self, other: IoUAccumulator) -> IoUAccumulator:
        self.intersection += other.intersection
        self.union += other.union
        return self

    def compute(self) -> dict[str, float]:
        """IoU in percent per class (NaN for a class absent from both prediction and target)."""
        with np.errstate(invalid="ignore", divide="ignore"):
            iou = 100.0 * self.intersection / self.union
        return {name: float(v) for name, v in zip(self.class_names, iou, strict=True)}


#: Range bands of ``RangeIoU``, metres from the ego (the BEV grid's centre).
RANGE_BANDS_M: tuple[float, ...] = (0.0, 10.0, 20.0, 30.0, math.inf)


@dataclass
class RangeIoU:
    """Per-class IoU of heading-up BEV masks in bands of distance from the ego (the grid centre).

    How far a camera BEV stays right is what limits a map matcher's range; the whole-grid IoU is
    dominated by the near cells, which are most of the pixels that hold a class.
    """

    class_names: tuple[str, ...]
    mpp: float
    edges: tuple[float, ...] = RANGE_BANDS_M
    bands: list[IoUAccumulator] = field(init=False)
    _masks: dict = field(init=False, default_factory=dict)

    def __post_init__(self) -> None:
        self.bands = [IoUAccumulator(self.class_names) for _ in self.edges[:-1]]

    def names(self) -> list[str]:
        """Band labels in metres, e.g. ``"10-20"``, ``"30-"`` for the open last band."""
        return band_names(self.edges)

    def _band_masks(self, h: int, w: int, device: torch.device) -> list[torch.Tensor]:
        key = (h, w, str(device))
        if key not in self._masks:
            v = (torch.arange(h, device=device, dtype=torch.float32) + 0.5 - h / 2) * self.mpp
            u = (torch.arange(w, device=device, dtype=torch.float32) + 0.5 - w / 2) * self.mpp
            r = torch.hypot(v[:, None], u[None, :])
            self._masks[key] = [(r >= a) & (r < b) for a, b in itertools.pairwise(self.edges)]
        return self._masks[key]

    def update(self, prob: torch.Tensor, target: torch.Tensor) -> None:
        for acc, where in zip(self.bands, self._band_masks(*prob.shape[-2:], prob.device), strict=True):
            acc.update(prob, target, where)

    def compute(self) -> dict[str, dict[str, float]]:
        """{band: {class: IoU in percent}}."""
        return {name: acc.compute() for name, acc in zip(self.names(), self.bands, strict=True)}


#: Shift along the heading by which ``along_heading_change`` compares a BEV with itself.
ALONG_HEADING_SHIFT_M = 5.0


def along_heading_change(
    masks: torch.Tensor, mpp: float, shift_m: float = ALONG_HEADING_SHIFT_M
) -> torch.Tensor:
    """[B] percent of the pixels of heading-up BEV masks [B, C, H, W] whose classes change when the BEV
    is shifted ``shift_m`` along the heading (its rows), over the overlap: what a single keyframe holds
    to place the car along its road. A straight road in the open, or between unbroken walls, gives ~0."""
    s = round(shift_m / mpp)
    if not 0 < s < masks.shape[-2]:
        raise ValueError(
            f"a shift of {shift_m} m at {mpp} m/px is not within the BEV's {masks.shape[-2]} rows"
        )
    b = masks > 0.5
    return 100.0 * (b[..., s:, :] != b[..., :-s, :]).any(1).flatten(1).float().mean(1)
