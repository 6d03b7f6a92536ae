"""Odometry for sequential localization, simulated from a dataset's ego poses.

A car's odometry measures its motion between keyframes, not where it is. Each drive's odometry starts
at its first keyframe's ego pose and integrates the ego poses' increments, each perturbed by zero-mean
Gaussian noise: ``noise_pct`` percent of the increment's length per axis (in the earlier keyframe's
ego frame) and ``noise_deg`` degrees of yaw. Real odometry also errs systematically, the same way over a
whole drive: a wheel-scale error (``scale_pct``: every increment's translation times 1 + N(0, scale_pct %))
and a heading drift (``drift_deg_per_100m``: N(0, drift) degrees of yaw added per 100 m driven), each
drawn once per drive. The errors accumulate as real odometry's do. Every draw comes from the drive's
name and ``seed`` alone (the systematic ones from a stream of their own, so adding them leaves the white
noise as it was): every run sees the same odometry.
"""

from __future__ import annotations

import math

import numpy as np
import torch

from holo.data.frames import Frame
from holo.data.priors import token_rng
from holo.errors import InputError
from holo.geometry import SE2


def simulated_odometry(
    frames: list[Frame],
    noise_pct: float = 0.0,
    noise_deg: float = 0.0,
    seed: int = 0,
    scale_pct: float = 0.0,
    drift_deg_per_100m: float = 0.0,
) -> dict[str, tuple[float, float, float]]:
    """Keyframes (each drive's in time order, as ``DatasetAdapter.frames`` gives them) -> their
    odometry poses by token."""
    sizes = {"noise_pct": noise_pct, "noise_deg": noise_deg, "scale_pct": scale_pct}
    sizes["drift_deg_per_100m"] = drift_deg_per_100m
    bad = {k: v for k, v in sizes.items() if not v >= 0}
    if bad:
        raise InputError(f"odometry noise must be >= 0, got {bad}")
    out: dict[str, tuple[float, float, float]] = {}
    last: dict[str, tuple[np.ndarray, SE2]] = {}  # drive -> (previous ego pose, its odometry pose)
    rngs: dict[str, np.random.Generator] = {}
    bias: dict[str, tuple[float, float]] = {}  # drive -> (scale, yaw radians per metre)
    for frame in frames:
        gt = np.asarray(frame.ego_pose, dtype=np.float64)
        if frame.scene not in last:
            odo = SE2(torch.from_numpy(gt))
            rngs[frame.scene] = token_rng(f"odometry:{frame.scene}", seed)
            z = token_rng(f"odometry-bias:{frame.scene}", seed).normal(0.0, 1.0, 2)
            bias[frame.scene] = (1 + z[0] * scale_pct / 100, math.radians(z[1] * drift_deg_per_100m) / 100)
        else:
            prev_gt, prev_odo = last[frame.scene]
            d = SE2(torch.from_numpy(gt)).relative_to(SE2(torch.from_numpy(prev_gt))).data.numpy()
            rng, step = rngs[frame.scene], math.hypot(d[0], d[1])
            # Always three draws, so a drive's noise does not depend on which increments are zero.
            e = rng.normal(0.0, 1.0, 3) * np.array(
                [noise_pct / 100 * step, noise_pct / 100 * step, math.radians(noise_deg)]
            )
            scale, drift = bias[frame.scene]
            d = np.array([scale * d[0], scale * d[1], d[2] + drift * step])
            odo = prev_odo.compose(SE2(torch.from_numpy(d + e)))
        last[frame.scene] = (gt, odo)
        out[frame.token] = tuple(float(x) for x in odo.data)
    return out
