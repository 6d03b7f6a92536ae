"""Training curves from a run's CSV logs, and the convergence figure (paper Fig. 4)."""

from __future__ import annotations

import csv
import math
import re
from pathlib import Path

import numpy as np

from holo.errors import InputError
from holo.viz.common import plt, save_figure

Curve = tuple[np.ndarray, np.ndarray]  # (steps, values), steps increasing


def read_training_log(run_dir: str | Path, required: bool = True) -> dict[str, Curve]:
    """Every metric a run logged (``RUN_DIR/csv/version_*/metrics.csv``), as (steps, values) per name.

    A resumed run writes a new version; where versions overlap, the later one's values win. A folder
    without a log is an error, or with ``required=False`` an empty log (an evaluation-only folder).
    """
    files = sorted(
        Path(run_dir).glob("csv/version_*/metrics.csv"), key=lambda p: int(p.parent.name.split("_")[1])
    )
    if not files and not required:
        return {}
    if not files:
        raise InputError(f"{run_dir}: no training log (expected csv/version_*/metrics.csv)")
    merged: dict[str, dict[int, float]] = {}
    for path in files:
        with path.open(newline="") as f:
            for row in csv.DictReader(f):
                step = int(row["step"])
                for name, text in row.items():
                    if name in ("step", "epoch") or text in ("", None):
                        continue
                    merged.setdefault(name, {})[step] = float(text)
    curves = {}
    for name, by_step in merged.items():
        steps = np.array(sorted(by_step))
        curves[name] = (steps, np.array([by_step[s] for s in steps]))
    return curves


def final_iteration(curves: dict[str, Curve], prefix: str) -> Curve:
    """The curve ``prefix/<i>`` of the last iteration i (e.g. ``train/pos_err_m``)."""
    found = {int(m.group(1)): k for k in curves if (m := re.fullmatch(re.escape(prefix) + r"/(\d+)", k))}
    if not found:
        raise InputError(f"the training log has no '{prefix}/<iteration>' metric")
    return curves[found[max(found)]]


def smooth(values: np.ndarray, window: int) -> np.ndarray:
    """Trailing moving average (shorter at the start), so a curve keeps its length and alignment."""
    c = np.cumsum(np.insert(values.astype(float), 0, 0.0))
    idx = np.arange(1, len(values) + 1)
    lo = np.maximum(idx - window, 0)
    return (c[idx] - c[lo]) / (idx - lo)


def convergence_figure(
    runs: dict[str, dict[str, Curve]], path: str | Path, window: int = 10, title: str | None = None
) -> Path:
    """Training position and yaw error of the final iteration vs step, and validation Recall@5 m.

    ``runs`` maps a label to ``read_training_log`` output; raw values are drawn faint, their trailing
    moving average over ``window`` logged points solid.
    """
    has_val = any("val/R@5m" in c for c in runs.values())
    fig, axes = plt.subplots(1, 3 if has_val else 2, figsize=(13 if has_val else 9, 3.6))
    panels = [
        ("train/pos_err_m", "training position error (m)"),
        ("train/yaw_err_deg", "training yaw error (°)"),
    ]
    for k, (label, curves) in enumerate(runs.items()):
        color = f"C{k}"
        for ax, (prefix, ylabel) in zip(axes, panels, strict=False):
            steps, vals = final_iteration(curves, prefix)
            ax.plot(steps, vals, color=color, alpha=0.2, lw=0.8)
            ax.plot(steps, smooth(vals, window), color=color, lw=1.8, label=label)
            ax.set_xlabel("step")
            ax.set_ylabel(ylabel)
        if has_val and "val/R@5m" in curves:
            steps, vals = curves["val/R@5m"]
            axes[2].plot(steps, vals, "o-", color=color, label=label)
    if has_val:
        axes[2].set_xlabel("step")
        axes[2].set_ylabel("validation Recall@5 m (%)")
    for ax in axes:
        ax.grid(alpha=0.3)
    axes[0].legend(fontsize=8)
    if title:
        fig.suptitle(title)
    fig.tight_layout()
    return save_figure(fig, path)


def bev_figure(
    runs: dict[str, tuple[dict[str, Curve], int]],
    path: str | Path,
    window: int = 10,
    title: str | None = None,
) -> Path:
    """BEV segmentation over training: the training BEV BCE and the validation road / building IoU.

    ``runs`` maps a label to (``read_training_log`` output, step offset): a run fine-tuned from another
    is drawn after it with the offset of the steps it started from.
    """
    fig, (ax_loss, ax_iou) = plt.subplots(1, 2, figsize=(10, 4.4))
    for k, (label, (curves, offset)) in enumerate(runs.items()):
        if "train/bce_bev" not in curves:
            raise InputError(f"run '{label}': its training log has no 'train/bce_bev'")
        color = f"C{k}"
        steps, vals = curves["train/bce_bev"]
        ax_loss.plot(steps + offset, vals, color=color, alpha=0.2, lw=0.8)
        ax_loss.plot(steps + offset, smooth(vals, window), color=color, lw=1.8, label=label)
        for name, style in (("val/iou_bev_road", "o-"), ("val/iou_bev_building", "s--")):
            if name in curves:
                steps, vals = curves[name]
                ax_iou.plot(
                    steps + offset, vals, style, color=color, label=f"{label}: {name.rsplit('_', 1)[1]}"
                )
    ax_loss.set_ylabel("training BEV BCE")
    ax_iou.set_ylabel("validation BEV IoU (%)")
    for ax in (ax_loss, ax_iou):
        ax.set_xlabel("step")
        ax.grid(alpha=0.3)
    ax_loss.legend(fontsize=8)
    if ax_iou.get_legend_handles_labels()[0]:  # runs validated at least once
        ax_iou.legend(fontsize=7, loc="upper center", bbox_to_anchor=(0.5, -0.18), ncol=2)
    if title:
        fig.suptitle(title)
    fig.tight_layout()
    return save_figure(fig, path)


def mean_over_last(curve: Curve, fraction: float = 0.1) -> float:
    """Mean of the last ``fraction`` of a curve's logged values (a training-error summary)."""
    vals = curve[1]
    n = max(1, math.ceil(fraction * len(vals)))
    return float(vals[-n:].mean())
