"""Dataset-agnostic keyframes: what an adapter (nuScenes, synthetic nuScenes, Argoverse 2) must provide.

An adapter yields ``Frame`` objects (images on disk, calibration, the ego's world pose, a location) and
describes each location's maps with ``LocationMaps``; everything below it (augmentation, map tiles,
noise, targets) is shared.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Protocol

import numpy as np
import shapely


@dataclass(frozen=True)
class CameraFrame:
    """One camera image of a keyframe and its calibration (camera: x right, y down, z forward)."""

    name: str
    image_path: Path
    intrinsics: np.ndarray  # [3, 3] of the image as stored on disk
    sensor2ego_rot: np.ndarray  # [3, 3]
    sensor2ego_trans: np.ndarray  # [3]
    # (height, width) in pixels that the dataset's tables give the image (its intrinsics are of that
    # size); None where the tables say nothing.
    size: tuple[int, int] | None = None


@dataclass(frozen=True)
class Frame:
    """A keyframe: cameras, the ego's world pose (x, y, yaw) in the location's metric frame (ENU, or an
    Argoverse 2 city frame: UTM minus the city origin), and where."""

    token: str
    scene: str
    location: str
    cameras: tuple[CameraFrame, ...]
    ego_pose: tuple[float, float, float]


@dataclass
class LocationMaps:
    """Map sources of one location: the SD (OSM) map and, if the dataset has them, HD drivable polygons
    and the true world's roads and buildings (``truth_path``, synthetic data only: an OSM file without
    the SD map's errors, in the same frame as the ego poses, never shifted by ``offset_m``)."""

    osm_path: Path
    origin: str  # a holo.osm.resolve_origin spec: built-in city name or "LAT,LON"
    offset_m: tuple[float, float] = (0.0, 0.0)
    hd_drivable: list[shapely.Polygon] = field(default_factory=list)
    truth_path: Path | None = None


class DatasetAdapter(Protocol):
    """What a dataset must implement to plug into holo's data layer."""

    def frames(self, split: str) -> list[Frame]:
        """Keyframes of a split, in a stable order."""
        ...

    def location_maps(self, location: str) -> LocationMaps:
        """The maps of a location (named in ``Frame.location``)."""
        ...
