"""Predicted BEV beside the truth, class by class, in the ego frame: where a camera BEV misses what
the map needs (one row per keyframe, probabilities on one colour scale, a ring at a chosen range)."""

from __future__ import annotations

from pathlib import Path

import matplotlib.pyplot as plt
import numpy as np
import torch
from matplotlib.lines import Line2D
from matplotlib.patches import Circle

from holo.geometry import GridSpec
from holo.viz.common import pose_arrow, save_figure, scale_bar


def bev_comparison_figure(
    rows: list[tuple[str, np.ndarray, np.ndarray]],
    grid: GridSpec,
    class_names: list[str],
    path: str | Path,
    ring_m: float | None = None,
    ring_label: str = "",
    title: str | None = None,
) -> Path:
    """One row per ``(label, predicted [C, H, W] probabilities, truth [C, H, W] masks)``; for each class
    its prediction and its truth side by side, on one 0-1 colour scale (the colour bar), the ego at
    the grid's origin facing up, a scale bar in metres and, with ``ring_m``, a ring at that range
    (``ring_label`` names it in the legend)."""
    if not rows:
        raise ValueError("bev_comparison_figure needs at least one row")
    n_cls = len(class_names)
    for label, pred, truth in rows:
        if pred.shape != truth.shape or pred.shape[0] != n_cls:
            raise ValueError(
                f"row '{label}': prediction {pred.shape} and truth {truth.shape} must both be "
                f"[{n_cls}, H, W] for classes {class_names}"
            )
    fig, axes = plt.subplots(
        len(rows), 2 * n_cls, figsize=(2.3 * 2 * n_cls + 0.8, 2.45 * len(rows) + 0.6), squeeze=False
    )
    # imshow centres pixel i at i; holo's continuous pixel coordinates put it at i + 0.5.
    centre = (grid.metric_to_pixel(torch.zeros(2, dtype=torch.float64)) - 0.5).tolist()
    image = None
    for r, (label, pred, truth) in enumerate(rows):
        for c, name in enumerate(class_names):
            for k, (layer, what) in enumerate(((pred[c], "predicted"), (truth[c], "truth"))):
                ax = axes[r, 2 * c + k]
                image = ax.imshow(layer, cmap="magma", vmin=0.0, vmax=1.0, interpolation="nearest")
                pose_arrow(ax, grid, (0.0, 0.0, 0.0), "limegreen", length_m=4.0)
                if ring_m is not None:
                    ax.add_patch(Circle(centre, ring_m / grid.mpp, fill=False, color="cyan", lw=1.0))
                if r == 0:
                    ax.set_title(f"{what}: {name}", fontsize=9)
                ax.set_xticks([])
                ax.set_yticks([])
                if c == 0 and k == 0:
                    ax.set_ylabel(label, fontsize=8)
                if r == len(rows) - 1 and c == 0 and k == 0:
                    scale_bar(ax, 10.0, grid.mpp)
    fig.subplots_adjust(
        left=0.05, right=0.9, top=0.9 if title else 0.94, bottom=0.06, wspace=0.05, hspace=0.08
    )
    bar = fig.add_axes((0.915, 0.2, 0.015, 0.6))
    fig.colorbar(image, cax=bar, label="probability (truth: 0 or 1)")
    handles = [Line2D([], [], color="limegreen", lw=2, label="ego, facing up")]
    if ring_m is not None:
        handles.append(Line2D([], [], color="cyan", lw=1, label=ring_label or f"{ring_m:g} m from the ego"))
    fig.legend(
        handles=handles, loc="lower center", ncol=2, fontsize=8, frameon=False, bbox_to_anchor=(0.47, 0.0)
    )
    if title:
        fig.suptitle(title, fontsize=10)
    return save_figure(fig, path, dpi=130)
