"""The paper's qualitative figure: the cameras, the predicted BEV, and the map tile with the BEV road
warped by the estimated homography, the true (green) and estimated (blue) poses and the path of the
iterates, with a zoom on the truth; scale bars in metres."""

from __future__ import annotations

from pathlib import Path

import cv2
import matplotlib.pyplot as plt
import numpy as np
import torch
from matplotlib.lines import Line2D
from matplotlib.patches import Patch
from matplotlib.ticker import FixedLocator, FuncFormatter, LogLocator, NullFormatter, NullLocator

from holo.geometry import GridSpec
from holo.viz.common import (
    BUILDING_RGB,
    ROAD_RGB,
    denormalize,
    layers_rgb,
    pose_arrow,
    save_figure,
    scale_bar,
)


def warp_to_tile(bev: np.ndarray, h: np.ndarray, map_grid: GridSpec) -> np.ndarray:
    """Warp [C, Hb, Wb] BEV layers into the tile with the BEV px -> tile px homography ``h``."""
    # cv2 samples at integer pixel centres; holo's pixel centres are at +0.5.
    shift = np.array([[1.0, 0, -0.5], [0, 1, -0.5], [0, 0, 1]])
    h_cv = shift @ h @ np.linalg.inv(shift)
    return np.stack(
        [cv2.warpPerspective(c.astype(np.float32), h_cv, (map_grid.width, map_grid.height)) for c in bev]
    )


#: nuScenes' rig, drawn as two rows (front, then back) as a driver would look.
RIG_LAYOUT = ("CAM_FRONT_LEFT", "CAM_FRONT", "CAM_FRONT_RIGHT", "CAM_BACK_LEFT", "CAM_BACK", "CAM_BACK_RIGHT")
ZOOM_HALF_M = 12.0


def _rig_order(names: list[str]) -> list[int]:
    """Camera indices in ``RIG_LAYOUT`` order where the rig is nuScenes', else as given."""
    if sorted(names) == sorted(RIG_LAYOUT):
        return [names.index(n) for n in RIG_LAYOUT]
    return list(range(len(names)))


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
    """Write the qualitative figure of one sample (batch index 0 of ``sample`` and ``out``): the
    cameras, the BEV in the ego frame, the map tile at the prior with the BEV road warped by the
    estimate and the poses, and a zoom around the truth. ``iterations``: whether ``out['pose_tile']``
    holds HOLO's iterates (drawn as a path)."""
    n = sample["images"].shape[0]
    cols = 3 if n > 3 else n
    rows = -(-n // cols)
    height = 1.5 * rows + 4.9
    fig = plt.figure(figsize=(11, height))
    gs = fig.add_gridspec(
        rows + 1, 3 * cols, height_ratios=[*([1.35] * rows), 3.9], hspace=0.2, wspace=0.08,
        top=1 - 0.45 / height, bottom=0.55 / height, left=0.01, right=0.99,
    )  # fmt: skip
    for k, i in enumerate(_rig_order(camera_names)):
        ax = fig.add_subplot(gs[k // cols, 3 * (k % cols) : 3 * (k % cols) + 3])
        ax.imshow(denormalize(sample["images"][i]))
        ax.set_title(camera_names[i], fontsize=8, pad=2)
        ax.axis("off")
    bev_prob = torch.sigmoid(out["bev_logits"][0].float()).cpu().numpy()
    h_est = out["homography"][-1][0].double().cpu().numpy()
    warped = warp_to_tile(bev_prob, h_est, map_grid)
    third = gs[rows, :].subgridspec(1, 3, wspace=0.05)
    ax = fig.add_subplot(third[0])
    ax.imshow(layers_rgb(bev_prob), interpolation="nearest")
    pose_arrow(ax, bev_grid, (0.0, 0.0, 0.0), "black", length_m=6.0)
    scale_bar(ax, 10.0, bev_grid.mpp)
    ax.set_title(f"BEV predicted, ego frame ({bev_grid.width_m:g} m)", fontsize=9)
    ax.axis("off")
    tile = layers_rgb(sample["map"])
    a = 0.45 * np.clip(warped[0], 0, 1)[..., None]  # the warped BEV road, blended in blue
    tile = np.clip(tile * (1 - a) + np.array([0.2, 0.4, 1.0]) * a, 0.0, 1.0)
    handles = [
        Patch(color=ROAD_RGB, label="SD-map road"),
        Patch(color=BUILDING_RGB, label="SD-map building"),
        Patch(color=(0.45, 0.6, 1.0), label="BEV road at the estimate"),
    ]
    gt = sample["pose_gt_tile"].double().cpu()
    for k, (half, arrow_m) in enumerate(((None, 8.0), (ZOOM_HALF_M, 3.0))):
        ax = fig.add_subplot(third[k + 1])
        ax.imshow(tile, interpolation="nearest")
        start = [map_grid.metric_to_pixel(torch.zeros(2, dtype=torch.float64)).numpy()]
        if "coarse_pose_tile" in out and iterations:  # the iterations start at the search's estimate
            coarse = out["coarse_pose_tile"][0]
            start.append(map_grid.metric_to_pixel(coarse[:2].double().cpu()).numpy())
            pose_arrow(ax, map_grid, coarse.tolist(), "orange", length_m=arrow_m)
        if iterations:
            uv = [map_grid.metric_to_pixel(p[0, :2].double().cpu()).numpy() for p in out["pose_tile"]]
            path_uv = np.vstack([*start, *uv])
            ax.plot(path_uv[:, 0], path_uv[:, 1], "o-", color="royalblue", ms=2.5, lw=0.8)
        ax.plot(*start[0], "s", color="black", ms=5)
        pose_arrow(ax, map_grid, gt.tolist(), "green", length_m=arrow_m)
        pose_arrow(ax, map_grid, out["pose_tile"][-1][0].tolist(), "blue", length_m=arrow_m)
        if half is None:
            scale_bar(ax, 20.0, map_grid.mpp)
            ax.set_title(f"SD map at the prior ({map_grid.width_m:g} m)", fontsize=9)
        else:
            c = map_grid.metric_to_pixel(gt[:2]).numpy()
            r = half / map_grid.mpp
            ax.set(xlim=(c[0] - r, c[0] + r), ylim=(c[1] + r, c[1] - r))
            scale_bar(ax, 5.0, map_grid.mpp)
            ax.set_title(f"zoom on the truth ({2 * half:g} m)", fontsize=9)
        ax.axis("off")
    handles += [
        Line2D([], [], marker="s", ls="", color="black", label="prior"),
        Patch(color="green", label="ground truth"),
        Patch(color="blue", label="estimate"),
    ]
    if "coarse_pose_tile" in out and iterations:
        handles.append(Patch(color="orange", label="exhaustive search"))
    if iterations:
        origin = "the search" if "coarse_pose_tile" in out else "the prior"
        handles.append(
            Line2D([], [], marker="o", ms=3, color="royalblue", label=f"HOLO iterates from {origin}")
        )
    fig.legend(
        handles=handles, loc="lower center", ncol=4, fontsize=8, frameon=False, bbox_to_anchor=(0.5, -0.02)
    )
    if title:
        fig.suptitle(title, fontsize=10, y=0.995)
    return save_figure(fig, path, dpi=150)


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
    # Matplotlib's log labels name decades only: a small run that spans one decade kept one label.
    plain = FuncFormatter(lambda v, _: f"{v:g}")
    scatter.xaxis.set_major_locator(FixedLocator([0, 0.5, 1, 2, 5, 10, 20, 50, 100]))
    scatter.xaxis.set_minor_locator(NullLocator())
    scatter.yaxis.set_major_locator(LogLocator(subs=(1.0, 2.0, 5.0)))
    scatter.yaxis.set_minor_formatter(NullFormatter())
    for axis in (scatter.xaxis, scatter.yaxis):
        axis.set_major_formatter(plain)
    bars.set_xticks(range(len(ticks)), ticks)
    bars.set(ylabel="R@2m (%)", ylim=(0, 100), title="R@2m by band of that change")
    for ax in (scatter, bars):
        ax.grid(alpha=0.3)
        ax.legend(fontsize=8)
    return save_figure(fig, path)
