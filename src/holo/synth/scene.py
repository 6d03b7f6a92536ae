"""What the true world is made of, shared by the world and its map features: the semantic classes of
the sidecar images, the generator's settings and the mesh of what stands on the ground."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

#: Semantic class ids of the sidecar images and of the ground raster.
CLASSES: dict[str, int] = {
    "sky": 0,
    "road": 1,
    "lane_marking": 2,
    "sidewalk": 3,
    "terrain": 4,
    "building": 5,
    "car": 6,
    "tree": 7,
    "pole": 8,
    "barrier": 9,
    "crossing": 10,
    "grass": 11,
    "parking": 12,
}


@dataclass(frozen=True)
class WorldConfig:
    """Generator settings of the true world."""

    lane_width: float = 3.25
    sidewalk_width: float = 2.5
    marking_width: float = 0.2
    dash_on: float = 3.0
    dash_off: float = 6.0
    floor_height: float = 3.0
    levels_range: tuple[int, int] = (2, 7)
    min_building_height: float = 3.0
    parked_car_spacing: float = 7.0
    parked_car_fraction: float = 0.4
    min_parking_road_width: float = 6.0
    tree_trunk_height: tuple[float, float] = (2.0, 3.0)
    tree_crown_radius: tuple[float, float] = (1.5, 3.0)
    lamp_height: tuple[float, float] = (6.0, 8.0)
    #: Nearest a tree or pole stands to the carriageway: one on it (as a real OSM traffic-signal node
    #: on the road way) moves to the kerb.
    kerb_clearance: float = 0.7


@dataclass
class Props:
    """Triangle mesh of what map features stand on the ground (trees, poles, barriers) with per-face
    semantic class, linear albedo and whether the face glows after dark (lamp heads)."""

    vertices: np.ndarray  # [V, 3] float64
    faces: np.ndarray  # [F, 3] int32
    face_class: np.ndarray  # [F] uint8, CLASSES id
    face_albedo: np.ndarray  # [F, 3] float32
    face_glow: np.ndarray  # [F] bool

    @classmethod
    def empty(cls) -> Props:
        return cls(
            np.zeros((0, 3)),
            np.zeros((0, 3), np.int32),
            np.zeros(0, np.uint8),
            np.zeros((0, 3), np.float32),
            np.zeros(0, bool),
        )
