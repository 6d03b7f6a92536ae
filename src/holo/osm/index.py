"""Spatial index over an ``OSMMap`` (shapely STRtree), so that a tile touches only nearby geometry."""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Protocol

import numpy as np
import shapely
from shapely import STRtree

from holo.geometry import GridSpec
from holo.osm.align import Alignment
from holo.osm.classes import FEATURE_CLASSES
from holo.osm.types import Building, MapFeature, Road


class MapLayers(Protocol):
    """What an index is built over: an ``OSMMap`` (the reader builds the index, so the index names only
    the map's fields, not the reader's type)."""

    roads: Sequence[Road]
    buildings: Sequence[Building]
    features: Sequence[MapFeature]
    alignment: Alignment
    bounds: tuple[float, float, float, float] | None
    source: str


def tile_footprint(x: float, y: float, yaw: float, grid: GridSpec, margin_m: float = 0.0) -> shapely.Polygon:
    """World polygon covered by a heading-up tile centred at (x, y) with heading ``yaw``, grown by a margin."""
    hf, hl = grid.height_m / 2 + margin_m, grid.width_m / 2 + margin_m
    fl = np.array([[hf, hl], [hf, -hl], [-hf, -hl], [-hf, hl]])  # forward/left corners, walking the boundary
    c, s = math.cos(yaw), math.sin(yaw)
    return shapely.Polygon(np.stack([x + c * fl[:, 0] - s * fl[:, 1], y + s * fl[:, 0] + c * fl[:, 1]], -1))


class MapIndex:
    """STRtrees over the road polylines, building polygons and feature elements of one map.

    Also holds, per element, the coordinate arrays the rasterizer transforms (road vertices; building
    rings, exterior first), per road width the buffered road polygons and, per feature class, its
    elements as the rasterizer draws them: points as discs of the class's size, lines as vertices and
    as bands of the class's width, areas as rings.
    """

    def __init__(self, osm_map: MapLayers) -> None:
        self.map = osm_map
        self.road_lines = np.array([r.line for r in osm_map.roads], dtype=object)
        self.building_polygons = np.array([b.polygon for b in osm_map.buildings], dtype=object)
        self.road_tree = STRtree(self.road_lines)
        self.building_tree = STRtree(self.building_polygons)
        self.road_coords = [r.coords for r in osm_map.roads]
        self.building_rings = [polygon_rings(b.polygon) for b in osm_map.buildings]
        self._road_polygons: dict[float, list[list[np.ndarray]]] = {}
        by_class: dict[str, list[MapFeature]] = {name: [] for name in FEATURE_CLASSES}
        for feature in osm_map.features:
            by_class[feature.cls].append(feature)
        self.feature_geoms = {
            name: np.array([f.geometry for f in elements], dtype=object)
            for name, elements in by_class.items()
        }
        self.feature_trees = {name: STRtree(g) for name, g in self.feature_geoms.items()}
        self._feature_rings: dict[tuple[str, bool], list[list[np.ndarray]]] = {}

    @property
    def bounds(self) -> tuple[float, float, float, float] | None:
        return self.map.bounds

    def query(
        self, x: float, y: float, yaw: float, grid: GridSpec, margin_m: float = 0.0
    ) -> tuple[np.ndarray, np.ndarray]:
        """Sorted indices of the roads and buildings intersecting the tile footprint (grown by a margin)."""
        footprint = tile_footprint(x, y, yaw, grid, margin_m)
        roads = self.road_tree.query(footprint, predicate="intersects")
        buildings = self.building_tree.query(footprint, predicate="intersects")
        return np.sort(roads), np.sort(buildings)

    def query_features(
        self, name: str, x: float, y: float, yaw: float, grid: GridSpec, margin_m: float = 0.0
    ) -> np.ndarray:
        """Sorted indices of the feature class's elements intersecting the tile footprint (grown)."""
        return np.sort(
            self.feature_trees[name].query(tile_footprint(x, y, yaw, grid, margin_m), "intersects")
        )

    def feature_lines(self, name: str) -> list[np.ndarray]:
        """Vertices [N, 2] of each element of a line class."""
        return [shapely.get_coordinates(g) for g in self.feature_geoms[name]]

    def feature_rings(self, name: str, wide: bool) -> list[list[np.ndarray]]:
        """Rings of each element of a feature class as an area: a point's disc and, with ``wide``, a
        line's band (the class's ``size_m``), an area's own rings."""
        key = (name, wide)
        if key not in self._feature_rings:
            fc, geoms = FEATURE_CLASSES[name], self.feature_geoms[name]
            if fc.geometry == "point" or (fc.geometry == "line" and wide):
                geoms = shapely.buffer(geoms, fc.size_m / 2.0, quad_segs=4) if len(geoms) else geoms
            self._feature_rings[key] = [polygon_rings(g) for g in geoms]
        return self._feature_rings[key]

    def road_polygon_rings(self, width_m: float) -> list[list[np.ndarray]]:
        """Rings (exterior first) of every road buffered to ``width_m`` metres, round caps and joins."""
        if width_m not in self._road_polygons:
            buffered = (
                shapely.buffer(self.road_lines, width_m / 2.0, quad_segs=4) if len(self.road_lines) else []
            )
            self._road_polygons[width_m] = [polygon_rings(p) for p in buffered]
        return self._road_polygons[width_m]


def polygon_rings(geom: shapely.Polygon | shapely.MultiPolygon) -> list[np.ndarray]:
    """All rings of a (multi)polygon as [N, 2] arrays: each part's exterior followed by its holes.

    cv2.fillPoly fills a set of rings with the even-odd rule, so holes need no orientation fix.
    """
    rings = []
    for part in shapely.get_parts(geom):
        rings.append(shapely.get_coordinates(part.exterior))
        rings.extend(shapely.get_coordinates(hole) for hole in part.interiors)
    return rings
