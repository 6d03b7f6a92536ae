"""Segmentation IoU per class, accumulated as intersection and union counts."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
import torch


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

    def update(self, prob: torch.Tensor, target: torch.Tensor) -> None:
        pred = prob.detach() > self.threshold
        tgt = target.detach() > 0.5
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
