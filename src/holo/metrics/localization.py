"""Localization metrics of the paper: Recall@{1,2,5,10} m and deg, APE, AOE, plus lateral/longitudinal error.

Recalls count errors strictly below the threshold and are reported in percent. Orientation errors are
wrapped, so 179 deg vs -179 deg is a 2 deg error.
"""

from __future__ import annotations

import itertools
import math
from dataclasses import dataclass, field

import numpy as np
import torch

from holo.geometry.angles import angle_diff

THRESHOLDS_M: tuple[float, ...] = (1.0, 2.0, 5.0, 10.0)
THRESHOLDS_DEG: tuple[float, ...] = (1.0, 2.0, 5.0, 10.0)
#: Bands of ``along_heading_change`` (percent of the true BEV's pixels) by which ``holo eval`` splits its
#: final estimate: near 0 nothing in one keyframe places the car along its road.
CHANGE_BANDS_PCT: tuple[float, ...] = (0.0, 1.0, 2.0, 5.0, 10.0, math.inf)
#: Bands of the number of keyframes before a keyframe in its drive, by which a sequential evaluation
#: splits its final estimate: how much drive the fusion had to read.
DRIVE_BANDS: tuple[float, ...] = (0.0, 1.0, 4.0, 8.0, 16.0, 32.0, math.inf)


@dataclass(frozen=True)
class PoseErrors:
    """Per-sample errors of estimated world poses against ground truth (numpy, float64)."""

    position_m: np.ndarray
    orientation_deg: np.ndarray
    lateral_m: np.ndarray
    longitudinal_m: np.ndarray
    forward_m: np.ndarray  # signed: the estimate's offset ahead of the truth, along its heading
    left_m: np.ndarray  # signed: the estimate's offset to the left of the truth


def pose_errors(pred: torch.Tensor | np.ndarray, gt: torch.Tensor | np.ndarray) -> PoseErrors:
    """Errors of [B, 3] (x, y, yaw) predictions; lateral/longitudinal (absolute) and forward/left
    (signed) are along the true heading."""
    pred = torch.as_tensor(pred, dtype=torch.float64).reshape(-1, 3)
    gt = torch.as_tensor(gt, dtype=torch.float64).reshape(-1, 3)
    d = pred[:, :2] - gt[:, :2]
    c, s = torch.cos(gt[:, 2]), torch.sin(gt[:, 2])
    longitudinal = d[:, 0] * c + d[:, 1] * s
    lateral = -d[:, 0] * s + d[:, 1] * c
    return PoseErrors(
        position_m=torch.linalg.norm(d, dim=1).numpy(),
        orientation_deg=torch.rad2deg(angle_diff(pred[:, 2], gt[:, 2]).abs()).numpy(),
        lateral_m=lateral.abs().numpy(),
        longitudinal_m=longitudinal.abs().numpy(),
        forward_m=longitudinal.numpy(),
        left_m=lateral.numpy(),
    )


def recall(errors: np.ndarray, thresholds: tuple[float, ...]) -> dict[str, float]:
    """Percentage of errors strictly below each threshold, keyed like the paper's columns ("1", "2", ...)."""
    n = max(len(errors), 1)
    return {f"{t:g}": 100.0 * float((errors < t).sum()) / n for t in thresholds}


#: The per-sample errors that ``LocalizationMetrics`` accumulates.
ERROR_FIELDS = ("position_m", "orientation_deg", "lateral_m", "longitudinal_m", "forward_m", "left_m")


@dataclass
class LocalizationMetrics:
    """Accumulates per-sample errors over batches and processes; renders the paper's table."""

    position_m: list[np.ndarray] = field(default_factory=list)
    orientation_deg: list[np.ndarray] = field(default_factory=list)
    lateral_m: list[np.ndarray] = field(default_factory=list)
    longitudinal_m: list[np.ndarray] = field(default_factory=list)
    forward_m: list[np.ndarray] = field(default_factory=list)
    left_m: list[np.ndarray] = field(default_factory=list)

    def update(self, pred: torch.Tensor | np.ndarray, gt: torch.Tensor | np.ndarray) -> PoseErrors:
        e = pose_errors(pred, gt)
        for name in ERROR_FIELDS:
            getattr(self, name).append(getattr(e, name))
        return e

    def merge(self, other: LocalizationMetrics) -> LocalizationMetrics:
        """Add another accumulator's samples to this one (e.g. from another process)."""
        for name in ERROR_FIELDS:
            getattr(self, name).extend(getattr(other, name))
        return self

    def values(self, name: str) -> np.ndarray:
        """All samples of one error (a name of ``ERROR_FIELDS``)."""
        parts = getattr(self, name)
        return np.concatenate(parts) if parts else np.zeros(0)

    @property
    def n(self) -> int:
        return int(sum(len(p) for p in self.position_m))

    def sync(self) -> LocalizationMetrics:
        """Gather samples from all torch.distributed processes (no-op when not distributed)."""
        if not (torch.distributed.is_available() and torch.distributed.is_initialized()):
            return self
        local = {k: self.values(k) for k in ERROR_FIELDS}
        gathered: list[dict[str, np.ndarray] | None] = [None] * torch.distributed.get_world_size()
        torch.distributed.all_gather_object(gathered, local)
        merged = LocalizationMetrics()
        for part in gathered:
            for k, v in part.items():
                getattr(merged, k).append(v)
        return merged

    def compute(self) -> dict:
        """Numbers in the paper's layout (percentages 0-100, metres, degrees)."""
        pos, ori = self.values("position_m"), self.values("orientation_deg")
        lat, lon = self.values("lateral_m"), self.values("longitudinal_m")
        mean = lambda a: float(a.mean()) if len(a) else float("nan")  # noqa: E731
        return {
            "n": len(pos),
            "position_recall": recall(pos, THRESHOLDS_M),
            "orientation_recall": recall(ori, THRESHOLDS_DEG),
            "ape_m": mean(pos),
            "aoe_deg": mean(ori),
            "median_position_m": float(np.median(pos)) if len(pos) else float("nan"),
            "median_orientation_deg": float(np.median(ori)) if len(ori) else float("nan"),
            "lateral_m": mean(lat),
            "longitudinal_m": mean(lon),
            # Errors every keyframe shares (a BEV drawn off-centre, say) do not average out over a drive.
            "bias_forward_m": mean(self.values("forward_m")),
            "bias_left_m": mean(self.values("left_m")),
        }


def band_names(edges: tuple[float, ...]) -> list[str]:
    """Labels of the bands between consecutive edges, e.g. ``"1-10"``, ``"30-"`` for an open last band."""
    label = [("" if math.isinf(x) else f"{x:g}") for x in edges]
    return [f"{a}-{b}" for a, b in itertools.pairwise(label)]


def stratified(metrics: LocalizationMetrics, key: np.ndarray, edges: tuple[float, ...]) -> dict[str, dict]:
    """``metrics.compute()`` of the samples whose ``key`` (one value per sample) falls in each band
    [a, b) of ``edges``, by ``band_names``; a band without samples has ``n`` 0 and NaN errors. Errors
    ``metrics`` does not hold (e.g. lateral ones read back from a report's samples) stay empty."""
    key = np.asarray(key, dtype=np.float64)
    if len(key) != metrics.n:
        raise ValueError(f"stratified: {len(key)} keys for {metrics.n} samples")
    names = [
        k for k in ("position_m", "orientation_deg", "lateral_m", "longitudinal_m") if getattr(metrics, k)
    ]
    out = {}
    for name, (a, b) in zip(band_names(edges), itertools.pairwise(edges), strict=True):
        inside = (key >= a) & (key < b)
        band = LocalizationMetrics(**{k: [metrics.values(k)[inside]] for k in names})
        out[name] = band.compute()
    return out


def localized_from(errors_m: np.ndarray, threshold_m: float = 2.0) -> int | None:
    """The first keyframe of a drive (errors in time order) from which every estimate to the drive's
    end is within ``threshold_m``; None when the last one is not."""
    outside = np.flatnonzero(~(np.asarray(errors_m, dtype=np.float64) < threshold_m))
    if not len(outside):
        return 0
    last = int(outside[-1]) + 1
    return last if last < len(errors_m) else None


def drive_summary(
    scene: list[str], index: np.ndarray, errors_m: np.ndarray, threshold_m: float = 2.0
) -> dict:
    """How long drives take to be localized: per drive (``scene``, keyframe ``index`` in it and its
    position error), ``localized_from``; the share of drives localized before they end and the median
    keyframes it took them."""
    index, errors_m = np.asarray(index), np.asarray(errors_m, dtype=np.float64)
    per_drive = {}
    for name in dict.fromkeys(scene):
        rows = np.flatnonzero(np.asarray(scene) == name)
        order = rows[np.argsort(index[rows], kind="stable")]
        per_drive[name] = localized_from(errors_m[order], threshold_m)
    done = [k for k in per_drive.values() if k is not None]
    return {
        "threshold_m": threshold_m,
        "n": len(per_drive),
        "localized_pct": 100.0 * len(done) / max(len(per_drive), 1),
        "median_keyframes": float(np.median(done)) if done else float("nan"),
        "localized_from": per_drive,
    }


def floor_for_coverage(errors_m: np.ndarray, std_m: np.ndarray, coverage: float = 0.95) -> float:
    """The smallest systematic floor f (m) for which ``coverage`` of the absolute errors lie within
    2 sqrt(std^2 + f^2): each sample needs sqrt(max(0, (e/2)^2 - std^2)), and f is their quantile."""
    e, s = np.abs(np.asarray(errors_m, dtype=np.float64)), np.asarray(std_m, dtype=np.float64)
    ok = np.isfinite(e) & np.isfinite(s)
    if not ok.any():
        return float("nan")
    need = np.sqrt(np.maximum(0.0, (e[ok] / 2) ** 2 - s[ok] ** 2))
    # A hair above the quantile: recalls count errors strictly within the bound.
    return float(np.quantile(need, coverage, method="higher")) * (1 + 1e-6)


def format_table(rows: dict[str, dict], title: str | None = None) -> str:
    """Render named results (``LocalizationMetrics.compute()`` dicts) as the paper's table, in text."""
    width = max([24, *(len(name) + 1 for name in rows)])
    head = (
        f"{'Method':<{width}}"
        + "".join(f"{f'R@{t:g}m':>8}" for t in THRESHOLDS_M)
        + "".join(f"{f'R@{t:g}°':>8}" for t in THRESHOLDS_DEG)
        + f"{'APE(m)':>9}{'AOE(°)':>9}{'n':>7}"
    )
    lines = ([title] if title else []) + [head, "-" * len(head)]
    for name, r in rows.items():
        pr, orr = r["position_recall"], r["orientation_recall"]
        lines.append(
            f"{name:<{width}}"
            + "".join(f"{pr[f'{t:g}']:8.2f}" for t in THRESHOLDS_M)
            + "".join(f"{orr[f'{t:g}']:8.2f}" for t in THRESHOLDS_DEG)
            + f"{r['ape_m']:9.2f}{r['aoe_deg']:9.2f}{r['n']:7d}"
        )
    return "\n".join(lines)


def markdown_table(rows: dict[str, dict], digits: int = 2) -> str:
    """Named results as a Markdown table in the paper's layout; a row may be partial (``-`` if missing)."""
    cols = (
        [f"R@{t:g}m" for t in THRESHOLDS_M] + [f"R@{t:g}°" for t in THRESHOLDS_DEG] + ["APE (m)", "AOE (°)"]
    )
    lines = ["| Method | " + " | ".join(cols) + " |", "|---|" + "---:|" * len(cols)]

    def cell(x) -> str:
        return "-" if x is None or (isinstance(x, float) and np.isnan(x)) else f"{x:.{digits}f}"

    for name, r in rows.items():
        pr, orr = r.get("position_recall", {}), r.get("orientation_recall", {})
        vals = [pr.get(f"{t:g}") for t in THRESHOLDS_M] + [orr.get(f"{t:g}") for t in THRESHOLDS_DEG]
        vals += [r.get("ape_m"), r.get("aoe_deg")]
        lines.append(f"| {name} | " + " | ".join(cell(v) for v in vals) + " |")
    return "\n".join(lines)
