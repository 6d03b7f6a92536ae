"""Frames, poses, grids and homographies shared by all of holo (see docs/conventions.md)."""

from holo.geometry.angles import angle_diff, wrap_angle
from holo.geometry.geodesy import LocalENU
from holo.geometry.grid import GridSpec
from holo.geometry.homography import (
    DLTResult,
    apply_homography,
    displacement_to_homography,
    dlt,
    homography_to_corners,
    homography_to_displacement,
    homography_to_pose,
    homography_to_relative_pose,
    pose_to_homography,
    quad_is_valid,
    relative_pose_to_homography,
)
from holo.geometry.linalg import inv3x3
from holo.geometry.se2 import SE2, rotation_matrix

__all__ = [
    "SE2",
    "DLTResult",
    "GridSpec",
    "LocalENU",
    "angle_diff",
    "apply_homography",
    "displacement_to_homography",
    "dlt",
    "homography_to_corners",
    "homography_to_displacement",
    "homography_to_pose",
    "homography_to_relative_pose",
    "inv3x3",
    "pose_to_homography",
    "quad_is_valid",
    "relative_pose_to_homography",
    "rotation_matrix",
    "wrap_angle",
]
