"""Noisy GPS priors: the ground-truth pose perturbed by uniform noise (paper: ±30 m, ±30°).

Training draws fresh noise; evaluation uses noise fixed per sample, derived from the sample token and a
seed, so that every evaluation of every model sees the same priors (the authors' code redraws them).
"""

from __future__ import annotations

import hashlib
import math

import numpy as np

from holo.geometry.angles import wrap_angle


def token_rng(token: str, seed: int = 0) -> np.random.Generator:
    """A generator that depends only on (token, seed): the same on every run, process and worker."""
    digest = hashlib.sha256(f"{seed}:{token}".encode()).digest()
    return np.random.default_rng(int.from_bytes(digest[:8], "little"))


def sample_prior(
    gt: tuple[float, float, float], noise_m: float, noise_deg: float, rng: np.random.Generator
) -> tuple[float, float, float]:
    """GT (x, y, yaw) plus independent uniform noise in [-noise_m, noise_m] per axis and ±noise_deg."""
    dx, dy = rng.uniform(-noise_m, noise_m, 2)
    dyaw = math.radians(rng.uniform(-noise_deg, noise_deg))
    return float(gt[0] + dx), float(gt[1] + dy), float(wrap_angle(gt[2] + dyaw))
