"""``holo data show``: one training sample in one figure, the first thing to check on a new dataset."""

from __future__ import annotations

from pathlib import Path

import matplotlib.pyplot as plt
import numpy as np
import torch

from holo.geometry import SE2, GridSpec
from holo.viz.common import denormalize, layers_rgb, pose_arrow, save_figure


def sample_figure(
    sample: dict, bev_grid: GridSpec, map_grid: GridSpec, camera_names: list[str], path: str | Path
) -> Path:
    """Cameras, the map tile with GT (green) and prior (orange) poses, map target and BEV target."""
    n = sample["images"].shape[0]
    fig = plt.figure(figsize=(16, 8.5))
    grid = fig.add_gridspec(2, max(n, 3) * 2)
    for i in range(n):
        ax = fig.add_subplot(grid[0, 2 * (i % max(n, 3)) : 2 * (i % max(n, 3)) + 2])
        ax.imshow(denormalize(sample["images"][i]))
        ax.set_title(camera_names[i] if i < len(camera_names) else f"camera {i}", fontsize=9)
        ax.axis("off")
    third = max(n, 3) * 2 // 3
    ax = fig.add_subplot(grid[1, 0:third])
    ax.imshow(layers_rgb(sample["map"]), interpolation="nearest")
    pose_arrow(ax, map_grid, (0.0, 0.0, 0.0), "orange", label="prior (tile centre)")
    pose_arrow(ax, map_grid, sample["pose_gt_tile"].tolist(), "green", label="ground truth")
    rel = SE2(sample["pose_gt_tile"].double())
    corners_m = bev_grid.pixel_to_metric(bev_grid.corners_px(torch.float64))
    bev_box = map_grid.metric_to_pixel(rel.apply(corners_m)).numpy()[[0, 1, 3, 2, 0]]
    ax.plot(bev_box[:, 0], bev_box[:, 1], "g--", lw=1, label="BEV extent")
    ax.set_title(
        f"map input {map_grid.height_m:g} m @ {map_grid.mpp:g} m/px (heading-up at the prior)", fontsize=9
    )
    ax.legend(loc="lower right", fontsize=7)
    ax.axis("off")
    ax = fig.add_subplot(grid[1, third : 2 * third])
    ax.imshow(layers_rgb(sample["map_target"]), interpolation="nearest")
    ax.set_title("map segmentation target", fontsize=9)
    ax.axis("off")
    ax = fig.add_subplot(grid[1, 2 * third :])
    ax.imshow(layers_rgb(sample["bev_target"]), interpolation="nearest")
    pose_arrow(ax, bev_grid, (0.0, 0.0, 0.0), "green")
    ax.set_title(f"BEV target {bev_grid.height_m:g} m @ {bev_grid.mpp:g} m/px (at the ego)", fontsize=9)
    ax.axis("off")
    err = np.hypot(*sample["pose_gt_tile"][:2].tolist())
    fig.suptitle(
        f"sample {sample['token']} ({sample['location']}): prior {err:.1f} m, "
        f"{np.degrees(float(sample['pose_gt_tile'][2])):.1f}° from ground truth",
        fontsize=11,
    )
    return save_figure(fig, path)
