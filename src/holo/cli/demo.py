"""``holo demo``: the most complete end-to-end run holo can do on a fresh machine."""

from __future__ import annotations

import argparse

import torch

from holo.geometry import (
    SE2,
    GridSpec,
    displacement_to_homography,
    homography_to_displacement,
    homography_to_pose,
    pose_to_homography,
)
from holo.metrics import LocalizationMetrics, format_table


def corner_noise_study(n: int, sigmas_px: tuple[float, ...], seed: int = 0) -> dict[str, dict]:
    """How a given 4-corner error (pixels, on the map tile) turns into pose error through DLT + pose-from-H.

    Priors are drawn as in the paper (±30 m, ±30°); the exact GT homography is perturbed by Gaussian
    corner noise and the pose is recovered exactly as the network's head does it.
    """
    g = torch.Generator().manual_seed(seed)
    bev, tile_grid = GridSpec(256, 256, 0.25), GridSpec(256, 256, 0.5)
    gt = SE2(
        torch.cat([torch.rand(n, 2, generator=g) * 2000 - 1000, torch.rand(n, 1, generator=g) * 6.28], 1)
    )
    noise = torch.cat(
        [torch.rand(n, 2, generator=g) * 60 - 30, torch.deg2rad(torch.rand(n, 1, generator=g) * 60 - 30)], 1
    )
    prior = gt.compose(SE2(noise))
    src = bev.corners_px(torch.float64)
    disp = homography_to_displacement(
        pose_to_homography(gt.to(torch.float64), prior.to(torch.float64), bev, tile_grid), src
    )
    rows = {}
    for sigma in sigmas_px:
        res = displacement_to_homography(
            disp + sigma * torch.randn(disp.shape, generator=g, dtype=torch.float64), src, dtype=torch.float64
        )
        est = homography_to_pose(res.h.double(), prior.to(torch.float64), bev, tile_grid)
        m = LocalizationMetrics()
        m.update(est.data[res.valid], gt.data[res.valid])
        rows[f"corner noise {sigma:g} px"] = m.compute()
    return rows


def run(args: argparse.Namespace) -> int:
    print("holo demo: pose recovery from noisy 4-corner homographies (BEV 64 m @ 0.25, map 128 m @ 0.5)")
    rows = corner_noise_study(args.samples, (0.0, 0.5, 1.0, 2.0, 4.0))
    print(format_table(rows, title=f"{args.samples} random poses, priors ±30 m / ±30°"))
    return 0


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("demo", help="run holo end to end on bundled data")
    p.add_argument("--samples", type=int, default=2000, help="number of random poses")
    p.set_defaults(func=run)
