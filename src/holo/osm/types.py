"""Map elements read from OpenStreetMap, already projected to a local ENU frame (metres)."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
import shapely


@dataclass
class Road:
    """A drivable OSM ``highway`` way as a polyline in ENU metres."""

    osm_id: int
    highway: str
    coords: np.ndarray  # [N, 2] float64, east/north metres
    lanes: int | None = None
    width: float | None = None  # metres, from the `width` tag when present
    oneway: bool = False
    tags: dict[str, str] = field(default_factory=dict)

    @property
    def line(self) -> shapely.LineString:
        return shapely.LineString(self.coords)


@dataclass
class Building:
    """A building footprint (closed way or multipolygon relation) in ENU metres, holes kept."""

    osm_id: int
    polygon: shapely.Polygon | shapely.MultiPolygon
    height: float | None = None  # metres, from `height` or `building:levels` when present
    tags: dict[str, str] = field(default_factory=dict)


@dataclass
class MapFeature:
    """An element of a feature class (``holo.osm.classes.FEATURE_CLASSES``) in ENU metres: a tree or a
    pole as a point, a footway or a fence as a line, a parking lot or a park as a (multi)polygon.
    ``mapped`` is False for an element a synthetic world holds that its OSM map does not."""

    osm_id: int
    cls: str
    geometry: shapely.Point | shapely.LineString | shapely.Polygon | shapely.MultiPolygon
    tags: dict[str, str] = field(default_factory=dict)
    mapped: bool = True
