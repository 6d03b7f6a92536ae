"""Pose estimates shared by every stage: HOLO's iterations, the search, the fusion.

An estimate is a relative pose in the prior's tile frame (docs/conventions.md) with the homography and
BEV corners it implies (``PoseState``); a model's outputs hold one per stage (``stack_states``). All
geometry runs in float32 with autocast disabled.
"""

from __future__ import annotations

from typing import TYPE_CHECKING, NamedTuple

import torch

from holo.geometry import SE2, GridSpec, homography_to_corners, relative_pose_to_homography

if TYPE_CHECKING:
    from holo.models.local_search import SearchStep


class PoseState(NamedTuple):
    """One estimate: H [B,3,3] (BEV px -> map px), corners [B,4,2], pose [B,3] (tile frame), valid [B]."""

    h: torch.Tensor
    corners: torch.Tensor
    pose: torch.Tensor
    valid: torch.Tensor


def float32_region(ref: torch.Tensor) -> torch.autocast:
    """An autocast-disabled context, so coordinate maths stays float32 inside bf16/fp16 training."""
    return torch.autocast(device_type=ref.device.type, enabled=False)


def prior_state(bev: GridSpec, map_grid: GridSpec, batch: int, device: torch.device) -> PoseState:
    """The initial estimate: the prior itself (identity relative pose)."""
    rel = SE2.identity(batch, dtype=torch.float32).to(device)
    with float32_region(rel.data):
        h = relative_pose_to_homography(rel, bev, map_grid)
        corners = homography_to_corners(h, bev.corners_px(device=device))
    return PoseState(h, corners, rel.data, torch.ones(batch, dtype=torch.bool, device=device))


def pose_state(pose: torch.Tensor, bev: GridSpec, map_grid: GridSpec) -> PoseState:
    """The estimate of a given relative pose [B, 3] (tile frame), e.g. a coarse stage's."""
    with float32_region(pose):
        rel = SE2(pose.float())
        h = relative_pose_to_homography(rel, bev, map_grid)
        corners = homography_to_corners(h, bev.corners_px(device=pose.device))
    return PoseState(h, corners, rel.data, torch.ones(pose.shape[0], dtype=torch.bool, device=pose.device))


def stack_states(
    states: list[PoseState], steps: list[SearchStep] | None = None
) -> dict[str, list[torch.Tensor]]:
    """Per-iteration estimates (and a local search's scored candidates) -> the model's output lists."""
    out = {
        "pose_tile": [s.pose for s in states],
        "homography": [s.h for s in states],
        "corners": [s.corners for s in states],
        "valid": [s.valid for s in states],
    }
    if steps:
        out["readout_logits"] = [s.logits for s in steps]
        out["readout_poses"] = [s.poses for s in steps]
        out["readout_spacing"] = [s.spacing for s in steps]
    return out
