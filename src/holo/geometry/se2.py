"""Batched SE(2) poses (x, y, yaw) in torch.

A pose ``T_a_b`` maps points from frame b into frame a: ``p_a = R(yaw) p_b + t``. The world pose of
the ego is ``T_world_ego``; ``p_world = pose.apply(p_ego)``.
"""

from __future__ import annotations

from collections.abc import Sequence

import torch

from holo.geometry.angles import wrap_angle


def rotation_matrix(yaw: torch.Tensor) -> torch.Tensor:
    """[...] yaw -> [..., 2, 2] counter-clockwise rotation matrices."""
    c, s = torch.cos(yaw), torch.sin(yaw)
    return torch.stack([torch.stack([c, -s], -1), torch.stack([s, c], -1)], -2)


class SE2:
    """A batch of planar rigid transforms stored as a [..., 3] tensor (x, y, yaw)."""

    __slots__ = ("data",)

    def __init__(self, data: torch.Tensor | Sequence[float]) -> None:
        data = torch.as_tensor(data)
        if not data.is_floating_point():
            data = data.to(torch.get_default_dtype())
        if data.shape[-1:] != (3,):
            raise ValueError(f"SE2 expects a [..., 3] tensor (x, y, yaw), got shape {tuple(data.shape)}")
        self.data = torch.cat([data[..., :2], wrap_angle(data[..., 2:])], -1)

    @classmethod
    def from_xy_yaw(cls, xy: torch.Tensor, yaw: torch.Tensor) -> SE2:
        return cls(torch.cat([xy, yaw.unsqueeze(-1)], -1))

    @classmethod
    def identity(cls, *batch: int, dtype: torch.dtype | None = None) -> SE2:
        return cls(torch.zeros(*batch, 3, dtype=dtype or torch.get_default_dtype()))

    @classmethod
    def from_matrix(cls, m: torch.Tensor) -> SE2:
        """[..., 3, 3] homogeneous rigid transforms -> SE2."""
        return cls.from_xy_yaw(m[..., :2, 2], torch.atan2(m[..., 1, 0], m[..., 0, 0]))

    @property
    def xy(self) -> torch.Tensor:
        return self.data[..., :2]

    @property
    def yaw(self) -> torch.Tensor:
        return self.data[..., 2]

    @property
    def shape(self) -> torch.Size:
        return self.data.shape[:-1]

    def matrix(self) -> torch.Tensor:
        """[..., 3, 3] homogeneous matrix."""
        m = torch.zeros(*self.shape, 3, 3, dtype=self.data.dtype, device=self.data.device)
        m[..., :2, :2] = rotation_matrix(self.yaw)
        m[..., :2, 2] = self.xy
        m[..., 2, 2] = 1.0
        return m

    def compose(self, other: SE2) -> SE2:
        """self ∘ other: apply ``other`` first, then ``self``."""
        xy = self.xy + (rotation_matrix(self.yaw) @ other.xy.unsqueeze(-1)).squeeze(-1)
        return SE2.from_xy_yaw(xy, self.yaw + other.yaw)

    __matmul__ = compose

    def inverse(self) -> SE2:
        rt = rotation_matrix(-self.yaw)
        return SE2.from_xy_yaw(-(rt @ self.xy.unsqueeze(-1)).squeeze(-1), -self.yaw)

    def apply(self, points: torch.Tensor) -> torch.Tensor:
        """Transform points [..., N, 2] (batch dims broadcast with the pose's)."""
        r = rotation_matrix(self.yaw)
        return points @ r.transpose(-1, -2) + self.xy.unsqueeze(-2)

    def relative_to(self, reference: SE2) -> SE2:
        """This pose expressed in the frame of ``reference``: ``reference⁻¹ ∘ self``."""
        return reference.inverse().compose(self)

    def to(self, *args, **kwargs) -> SE2:
        return SE2(self.data.to(*args, **kwargs))

    def __getitem__(self, index) -> SE2:
        return SE2(self.data[index])

    def __len__(self) -> int:
        return self.data.shape[0]

    def __repr__(self) -> str:
        return f"SE2({self.data.tolist()})"
