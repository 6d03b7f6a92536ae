"""Shared drawing helpers: map tiles as colour images, pose arrows in grid pixels, atomic PNG saving."""

from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.font_manager as fm
import matplotlib.pyplot as plt
import numpy as np
import torch
from mpl_toolkits.axes_grid1.anchored_artists import AnchoredSizeBar

from holo.data.augment import IMAGENET_MEAN, IMAGENET_STD
from holo.files import atomic_path
from holo.geometry import GridSpec

ROAD_RGB = np.array([0.55, 0.55, 0.55])
BUILDING_RGB = np.array([0.85, 0.45, 0.3])


def denormalize(image: torch.Tensor) -> np.ndarray:
    """[3, H, W] ImageNet-normalised tensor -> [H, W, 3] RGB in [0, 1]."""
    img = image.detach().cpu().numpy().transpose(1, 2, 0) * IMAGENET_STD + IMAGENET_MEAN
    return np.clip(img, 0.0, 1.0)


def layers_rgb(layers: np.ndarray | torch.Tensor) -> np.ndarray:
    """[2, H, W] (road, building) masks or probabilities -> [H, W, 3] picture on white."""
    m = np.asarray(layers.detach().cpu() if isinstance(layers, torch.Tensor) else layers, dtype=np.float64)
    rgb = np.ones((*m.shape[1:], 3))
    for channel, colour in ((1, BUILDING_RGB), (0, ROAD_RGB)):
        a = np.clip(m[channel], 0, 1)[..., None]
        rgb = rgb * (1 - a) + colour * a
    return rgb


def pose_arrow(
    ax, grid: GridSpec, pose_tile, colour: str, length_m: float = 8.0, label: str | None = None
) -> None:
    """Draw a pose (forward, left, yaw in the grid's frame) as an arrow in grid pixels."""
    f, l, yaw = (float(v) for v in pose_tile)
    u, v = grid.metric_to_pixel(torch.tensor([f, l], dtype=torch.float64)).tolist()
    du, dv = -np.sin(yaw) * length_m / grid.mpp, -np.cos(yaw) * length_m / grid.mpp
    ax.arrow(
        u,
        v,
        du,
        dv,
        color=colour,
        width=0.08 * length_m / grid.mpp,
        head_width=0.3 * length_m / grid.mpp,
        length_includes_head=True,
        label=label,
    )


def save_figure(fig, path: str | Path, dpi: int = 110) -> Path:
    """Save a figure as PNG atomically (temp file in the same folder, then rename) and close it."""
    path = Path(path)
    try:
        with atomic_path(path) as tmp:
            fig.savefig(tmp, dpi=dpi, bbox_inches="tight", format="png")
    finally:
        plt.close(fig)
    return path


def scale_bar(ax, metres: float, mpp: float, loc: str = "lower left") -> None:
    """A scale bar of ``metres`` on an axis drawn in pixels of ``mpp`` metres."""
    bar = AnchoredSizeBar(
        ax.transData, metres / mpp, f"{metres:g} m", loc, pad=0.4, color="black", frameon=True,
        size_vertical=max(metres / mpp / 25, 0.4), fontproperties=fm.FontProperties(size=8),
    )  # fmt: skip
    bar.patch.set(alpha=0.8, edgecolor="none")
    ax.add_artist(bar)
