"""Angle helpers. Yaw is counter-clockwise from east (+x), in radians, wrapped to (-pi, pi]."""

from __future__ import annotations

import math

import numpy as np
import torch

ArrayLike = torch.Tensor | np.ndarray | float


def wrap_angle(angle: ArrayLike) -> ArrayLike:
    """Wrap an angle (radians) to (-pi, pi]; works on floats, numpy arrays and tensors."""
    if isinstance(angle, torch.Tensor):
        return math.pi - torch.remainder(math.pi - angle, 2 * math.pi)
    if isinstance(angle, np.ndarray):
        return math.pi - np.mod(math.pi - angle, 2 * math.pi)
    return math.pi - math.fmod(math.fmod(math.pi - float(angle), 2 * math.pi) + 2 * math.pi, 2 * math.pi)


def angle_diff(a: ArrayLike, b: ArrayLike) -> ArrayLike:
    """Signed difference a - b wrapped to (-pi, pi]."""
    return wrap_angle(a - b)
