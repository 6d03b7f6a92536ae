"""Small closed-form linear algebra that exports to ONNX (which has no matrix inverse or solve op)."""

from __future__ import annotations

import torch


def inv3x3(m: torch.Tensor) -> torch.Tensor:
    """Inverse of [..., 3, 3] matrices by the adjugate over the determinant (no check for singularity:
    callers pass calibration and augmentation matrices, which are invertible by construction)."""
    a, b, c = m[..., 0, 0], m[..., 0, 1], m[..., 0, 2]
    d, e, f = m[..., 1, 0], m[..., 1, 1], m[..., 1, 2]
    g, h, i = m[..., 2, 0], m[..., 2, 1], m[..., 2, 2]
    co = torch.stack(
        [e * i - f * h, c * h - b * i, b * f - c * e,
         f * g - d * i, a * i - c * g, c * d - a * f,
         d * h - e * g, b * g - a * h, a * e - b * d],
        -1,
    )  # fmt: skip
    det = a * co[..., 0] + b * co[..., 3] + c * co[..., 6]
    return (co / det.unsqueeze(-1)).unflatten(-1, (3, 3))
