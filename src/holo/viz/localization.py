"""The paper's qualitative figure: cameras, BEV before/after warping by the estimated homography, and the
map tile with the true (green) and estimated (blue) poses and the path of the iterates."""

from __future__ import annotations

from pathlib import Path

import cv2
import matplotlib.pyplot as plt
import numpy as np
import torch

from holo.geometry import GridSpec
from holo.viz.common import denormalize, layers_rgb, pose_arrow, save_figure


def warp_to_tile(bev: np.ndarray, h: np.ndarray, map_grid: GridSpec) -> np.ndarray:
    """Warp [C, Hb, Wb] BEV layers into the tile with the BEV px -> tile px homography ``h``."""
    # cv2 samples at integer pixel centres; holo's pixel centres are at +0.5.
    shift = np.array([[1.0, 0, -0.5], [0, 1, -0.5], [0, 0, 1]])
    h_cv = shift @ h @ np.linalg.inv(shift)
    return np.stack(
        [cv2.warpPerspective(c.astype(np.float32), h_cv, (map_grid.width, map_grid.height)) for c in bev]
    )


def localization_figure(
    sample: dict,
    out: dict,
    bev_grid: GridSpec,
    map_grid: GridSpec,
    camera_names: list[str],
    path: str | Path,
    title: str = "",
    iterations: bool = True,
) -> Path:
    """Write the qualitative figure of one sample (batch index 0 of ``sample`` and ``out``);
    ``iterations``: whether ``out['pose_tile']`` holds HOLO's iterates (drawn as a path)."""
    n = sample["images"].shape[0]
    fig = plt.figure(figsize=(18, 8.2))
    gs = fig.add_gridspec(2, 12, height_ratios=[1, 2.6])
    for i in range(n):
        ax = fig.add_subplot(gs[0, 2 * i : 2 * i + 2])
        ax.imshow(denormalize(sample["images"][i]))
        ax.set_title(camera_names[i], fontsize=8)
        ax.axis("off")
    bev_prob = torch.sigmoid(out["bev_logits"][0].float()).cpu().numpy()
    h_est = out["homography"][-1][0].double().cpu().numpy()
    warped = warp_to_tile(bev_prob, h_est, map_grid)
    for k, (img, name) in enumerate(
        [(bev_prob, "BEV segmentation (predicted)"), (warped, "BEV warped by the estimated H")]
    ):
        ax = fig.add_subplot(gs[1, 3 * k : 3 * k + 3])
        ax.imshow(layers_rgb(img), interpolation="nearest")
        ax.set_title(name, fontsize=9)
        ax.axis("off")
    ax = fig.add_subplot(gs[1, 6:12])
    tile = layers_rgb(sample["map"])
    a = 0.4 * np.clip(warped[0], 0, 1)[..., None]  # the warped BEV road, blended in blue
    tile = np.clip(tile * (1 - a) + np.array([0.2, 0.4, 1.0]) * a, 0.0, 1.0)
    ax.imshow(tile, interpolation="nearest")
    path_uv = np.array([map_grid.metric_to_pixel(p[0, :2].double().cpu()).numpy() for p in out["pose_tile"]])
    start = [map_grid.metric_to_pixel(torch.zeros(2, dtype=torch.float64)).numpy()]
    if "coarse_pose_tile" in out:  # coarse-to-fine: the iterations start at the exhaustive estimate
        coarse = out["coarse_pose_tile"][0]
        start.append(map_grid.metric_to_pixel(coarse[:2].double().cpu()).numpy())
        pose_arrow(ax, map_grid, coarse.tolist(), "orange", label="exhaustive search")
    if iterations:
        path_uv = np.vstack([*start, path_uv])
        origin = "the search" if "coarse_pose_tile" in out else "the prior"
        ax.plot(
            path_uv[:, 0],
            path_uv[:, 1],
            "o-",
            color="royalblue",
            ms=3,
            lw=1,
            label=f"HOLO iterates (from {origin})",
        )
    ax.plot(*start[0], "s", color="black", ms=5, label="prior (tile centre)")
    pose_arrow(ax, map_grid, sample["pose_gt_tile"].tolist(), "green", label="ground truth")
    pose_arrow(ax, map_grid, out["pose_tile"][-1][0].tolist(), "blue", label="estimate")
    ax.legend(loc="lower right", fontsize=8)
    ax.set_title("SD map tile at the prior, warped BEV road in blue", fontsize=9)
    ax.axis("off")
    if title:
        fig.suptitle(title, fontsize=11)
    return save_figure(fig, path)


def observability_figure(
    samples: dict[str, dict], bands: dict[str, dict[str, dict]], path: str | Path, field: str
) -> Path:
    """Each run's per-sample position error against ``field`` of its samples (how much the true BEV
    changes along the heading, percent), and its R@2m in each band of that change (``bands``: the
    metrics per band of each run, ``holo.metrics.stratified``): where one keyframe holds nothing to
    place the car along its road, every map matcher's error spreads along it."""
    fig, (scatter, bars) = plt.subplots(1, 2, figsize=(13, 4.5))
    width = 0.8 / max(len(samples), 1)
    for k, (label, smp) in enumerate(samples.items()):
        change, err = np.asarray(smp[field], dtype=float), np.asarray(smp["position_m"], dtype=float)
        scatter.scatter(change, np.maximum(err, 1e-2), s=6, alpha=0.5, label=label)
        recall = [r["position_recall"]["2"] for r in bands[label].values()]
        bars.bar(np.arange(len(recall)) + (k - (len(samples) - 1) / 2) * width, recall, width, label=label)
    # Runs of one split share their samples; the counts are the last run's.
    ticks = [f"{name} %\n(n {r['n']})" for name, r in bands[label].items()]
    scatter.set(xscale="symlog", yscale="log", ylabel="position error (m)", title="each sample")
    scatter.set(xlabel="true BEV changed by a 5 m shift along the heading (%)")
    scatter.axhline(2.0, color="grey", lw=0.8, ls="--")
    bars.set_xticks(range(len(ticks)), ticks)
    bars.set(ylabel="R@2m (%)", ylim=(0, 100), title="R@2m by band of that change")
    for ax in (scatter, bars):
        ax.grid(alpha=0.3)
        ax.legend(fontsize=8)
    return save_figure(fig, path)
