"""Reading drivable roads, building footprints and the feature classes from OSM files (.osm, .osm.bz2,
.osm.pbf) with pyosmium.

Roads are ``highway`` ways of the configured classes, kept as polylines. Buildings are closed
``building`` ways and ``type=multipolygon`` relations with a ``building`` tag, as polygons with holes
(relations are assembled into rings by libosmium's area assembler). Elements of the feature classes
(``holo.osm.classes.FEATURE_CLASSES``) are kept as points (nodes), lines (ways) or areas (closed ways
and multipolygon relations), each in the first class whose tags match. Underground elements are skipped;
ways with nodes missing from the extract and relations that cannot be assembled are dropped and
counted. All coordinates are projected in one vectorised call through an ``Alignment``.
"""

from __future__ import annotations

import math
import os
import re
from dataclasses import asdict, dataclass, field
from functools import cached_property
from pathlib import Path

import numpy as np
import osmium
import shapely

from holo.errors import InputError
from holo.log import progress_bar
from holo.osm.align import Alignment, resolve_origin
from holo.osm.classes import DEFAULT_ROAD_CLASSES, FEATURE_CLASSES, FeatureClass
from holo.osm.index import MapIndex
from holo.osm.types import Building, MapFeature, Road

#: Refuse alignments whose origin lies farther than this from every element (a wrong city, swapped lat/lon).
MAX_ORIGIN_DISTANCE_M = 50_000.0

#: Height assumed per storey when only ``building:levels`` is tagged.
METRES_PER_LEVEL = 3.0

_SUFFIXES = (".osm", ".osm.bz2", ".osm.gz", ".osm.pbf", ".pbf")
_NUMBER = re.compile(r"^\s*([-+]?\d+(?:\.\d+)?)")


@dataclass
class OSMStats:
    """What a read kept, skipped and dropped."""

    nodes: int = 0
    ways: int = 0
    relations: int = 0
    roads: int = 0
    roads_by_class: dict[str, int] = field(default_factory=dict)
    buildings_from_ways: int = 0
    buildings_from_relations: int = 0
    features_by_class: dict[str, int] = field(default_factory=dict)
    skipped_underground: int = 0
    dropped_missing_nodes: int = 0  # roads and building ways referencing nodes absent from the file
    dropped_unclosed: int = 0  # building ways that are not closed rings
    dropped_incomplete_relations: int = 0  # multipolygons libosmium could not assemble (members missing)
    skipped_features_underground: int = 0
    dropped_features: int = 0  # feature ways with nodes missing or open area rings

    @property
    def buildings(self) -> int:
        return self.buildings_from_ways + self.buildings_from_relations

    def as_dict(self) -> dict[str, object]:
        return {**asdict(self), "buildings": self.buildings}


@dataclass
class OSMMap:
    """Roads, buildings and feature-class elements of one OSM file in a dataset's metric frame."""

    roads: list[Road]
    buildings: list[Building]
    stats: OSMStats
    alignment: Alignment
    bounds: tuple[float, float, float, float] | None  # (xmin, ymin, xmax, ymax) metres; None if empty
    source: str = ""
    features: list[MapFeature] = field(default_factory=list)

    @cached_property
    def index(self) -> MapIndex:
        """The spatial index of this map, built on first use."""
        return MapIndex(self)


def _number(value: str | None) -> float | None:
    m = _NUMBER.match(value) if value else None
    return float(m.group(1)) if m else None


def _is_underground(tags: dict[str, str]) -> bool:
    layer = _number(tags.get("layer"))
    return (
        (layer is not None and layer < 0)
        or tags.get("location") in ("underground", "underwater")
        or tags.get("tunnel") in ("yes", "culvert")
    )


def _feature_class(tags, geometry: str, classes: tuple[FeatureClass, ...]) -> FeatureClass | None:
    """The first of ``classes`` of this geometry whose tags match, else None."""
    return next((c for c in classes if c.geometry == geometry and c.matches(tags)), None)


def _road(osm_id: int, tags: dict[str, str], coords: np.ndarray) -> Road:
    lanes = _number(tags.get("lanes"))
    return Road(
        osm_id=osm_id,
        highway=tags["highway"],
        coords=coords,
        lanes=int(lanes) if lanes is not None and lanes > 0 else None,
        width=_number(tags.get("width")),
        oneway=tags.get("oneway") in ("yes", "true", "1", "-1"),
        tags=tags,
    )


def _height(tags: dict[str, str]) -> float | None:
    height = _number(tags.get("height"))
    levels = _number(tags.get("building:levels"))
    return height if height is not None else (levels * METRES_PER_LEVEL if levels is not None else None)


def _check_path(path: Path) -> None:
    if not path.is_file():
        raise InputError(f"{path}: no such OSM file")
    if not path.name.lower().endswith(_SUFFIXES):
        raise InputError(f"{path}: unsupported OSM file type (expected one of {', '.join(_SUFFIXES)})")


def read_osm(
    path: str | os.PathLike,
    alignment: Alignment | str | tuple[float, float] | None = None,
    road_classes: tuple[str, ...] | list[str] | None = None,
    skip_underground: bool = True,
    max_origin_distance_m: float = MAX_ORIGIN_DISTANCE_M,
    progress: bool | None = None,
    feature_classes: tuple[str, ...] | list[str] | None = None,
) -> OSMMap:
    """Read roads, buildings and feature-class elements of an OSM file, projected through ``alignment``.

    ``alignment`` is anything ``resolve_origin`` accepts; None centres a local ENU frame on the data.
    ``road_classes`` defaults to ``DEFAULT_ROAD_CLASSES``, ``feature_classes`` (names of
    ``FEATURE_CLASSES``) to all of them. Underground means ``layer < 0``,
    ``location=underground|underwater`` or ``tunnel=yes|culvert``. ``progress`` False hides the progress
    bar (``holo.log.progress_bar``: drawn only on a terminal). Unreadable files and origins farther than ``max_origin_distance_m`` from all
    the data raise ``InputError``.
    """
    path = Path(path)
    _check_path(path)
    classes = frozenset(DEFAULT_ROAD_CLASSES if road_classes is None else road_classes)
    names = tuple(FEATURE_CLASSES) if feature_classes is None else tuple(feature_classes)
    unknown = [n for n in names if n not in FEATURE_CLASSES]
    if unknown:
        raise InputError(f"unknown feature classes {unknown}: choose from {', '.join(FEATURE_CLASSES)}")
    wanted = tuple(FEATURE_CLASSES[n] for n in names)
    area_keys = sorted({"building", *(k for c in wanted if c.geometry == "area" for k, _ in c.tags)})
    stats = OSMStats()
    road_meta: list[tuple[int, dict[str, str]]] = []
    building_meta: list[tuple[int, dict[str, str], bool]] = []  # (osm id, tags, from relation)
    # (lon, lat) coordinates: one list per road; per building a list of polygons, each a list of rings
    # with the exterior first.
    road_lonlat: list[list[tuple[float, float]]] = []
    building_rings: list[list[list[list[tuple[float, float]]]]] = []
    expected_relations: set[int] = set()
    # Feature elements: (osm id, class, tags, geometry) and, like buildings, polygons of rings (a point
    # and a line are one polygon of one ring).
    feature_meta: list[tuple[int, str, dict[str, str], str]] = []
    feature_rings: list[list[list[list[tuple[float, float]]]]] = []
    expected_areas: dict[int, FeatureClass] = {}

    def way_coords(way: osmium.osm.Way) -> list[tuple[float, float]] | None:
        nodes = way.nodes
        if not all(n.location.valid() for n in nodes):
            stats.dropped_missing_nodes += 1
            return None
        return [(n.lon, n.lat) for n in nodes]

    try:
        processor = osmium.FileProcessor(str(path)).with_areas(osmium.filter.KeyFilter(*area_keys))
        bar = progress_bar(desc=f"reading {path.name}", unit=" objects", disable=progress is False)
        count = 0
        for count, obj in enumerate(processor, 1):
            if count % 10_000 == 0:
                bar.update(10_000)
            kind = obj.type_str()
            if kind == "n":
                stats.nodes += 1
                if wanted and len(obj.tags):
                    fc = _feature_class(obj.tags, "point", wanted)
                    if fc is not None and obj.location.valid():
                        feature_meta.append((obj.id, fc.name, dict(obj.tags), "point"))
                        feature_rings.append([[[(obj.location.lon, obj.location.lat)]]])
            elif kind == "w":
                stats.ways += 1
                tags = obj.tags
                is_road = tags.get("highway") in classes
                is_building = tags.get("building", "no") != "no"
                feature = None
                if wanted and not is_building:
                    feature = _feature_class(tags, "line", wanted) or _feature_class(tags, "area", wanted)
                if feature is not None:
                    _way_feature(obj, feature, stats, skip_underground, feature_meta, feature_rings)
                if not (is_road or is_building):
                    continue
                tags = dict(tags)
                if skip_underground and _is_underground(tags):
                    stats.skipped_underground += 1
                    continue
                if is_building and not obj.is_closed():
                    stats.dropped_unclosed += 1
                    is_building = False
                if not (is_road or is_building):
                    continue
                coords = way_coords(obj)
                if coords is None or len(coords) < 2:
                    continue
                if is_road:
                    road_meta.append((obj.id, tags))
                    road_lonlat.append(coords)
                if is_building and len(coords) >= 4:
                    building_meta.append((obj.id, tags, False))
                    building_rings.append([[coords]])
            elif kind == "r":
                stats.relations += 1
                tags = obj.tags
                if tags.get("type") == "multipolygon" and tags.get("building", "no") != "no":
                    if skip_underground and _is_underground(dict(tags)):
                        stats.skipped_underground += 1
                    else:
                        expected_relations.add(obj.id)
                elif tags.get("type") == "multipolygon" and wanted:
                    fc = _feature_class(tags, "area", wanted)
                    if fc is not None and not (skip_underground and _is_underground(dict(tags))):
                        expected_areas[obj.id] = fc
            elif kind == "a" and not obj.from_way() and obj.orig_id() in expected_relations:
                polygons = [
                    [
                        [(n.lon, n.lat) for n in outer],
                        *([(n.lon, n.lat) for n in inner] for inner in obj.inner_rings(outer)),
                    ]
                    for outer in obj.outer_rings()
                ]
                if polygons:
                    expected_relations.discard(obj.orig_id())
                    building_meta.append((obj.orig_id(), dict(obj.tags), True))
                    building_rings.append(polygons)
            elif kind == "a" and not obj.from_way() and obj.orig_id() in expected_areas:
                polygons = [
                    [
                        [(n.lon, n.lat) for n in outer],
                        *([(n.lon, n.lat) for n in inner] for inner in obj.inner_rings(outer)),
                    ]
                    for outer in obj.outer_rings()
                ]
                if polygons:
                    fc = expected_areas.pop(obj.orig_id())
                    feature_meta.append((obj.orig_id(), fc.name, dict(obj.tags), "area"))
                    feature_rings.append(polygons)
        bar.update(count % 10_000)
        bar.close()
    except (RuntimeError, osmium.InvalidLocationError) as exc:
        # libosmium reports corrupt or truncated input as RuntimeError subclasses, a coordinate that is
        # no number (lat="abc", "nan") as InvalidLocationError.
        raise InputError(f"{path}: cannot read OSM data ({exc})") from None
    stats.dropped_incomplete_relations = len(expected_relations) + len(expected_areas)

    # Flatten every ring into one array so that the projection is a single vectorised call.
    rings = [np.asarray(r, dtype=np.float64).reshape(-1, 2) for r in road_lonlat]
    rings += [
        np.asarray(ring, dtype=np.float64)
        for polys in (*building_rings, *feature_rings)
        for poly in polys
        for ring in poly
    ]
    lonlat = np.concatenate(rings) if rings else np.zeros((0, 2))
    # Bounds and a data-centred frame follow the roads and buildings alone, so that the paper's map
    # (and every raster built over it) is the same whichever feature classes are read.
    n_base = sum(len(r) for r in road_lonlat) + sum(len(r) for b in building_rings for p in b for r in p)
    base = lonlat[:n_base]
    if alignment is None:
        if len(base) == 0:
            raise InputError(
                f"{path}: the extract holds no roads or buildings (nothing to centre a local frame on)"
            )
        lo, hi = base.min(0), base.max(0)
        alignment = Alignment("data-centre", float((lo[1] + hi[1]) / 2), float((lo[0] + hi[0]) / 2))
    else:
        alignment = resolve_origin(alignment)
    xy = alignment.project(lonlat[:, 0], lonlat[:, 1]) if len(lonlat) else np.zeros((0, 2))
    bounds = None
    if n_base:
        bounds = (*map(float, xy[:n_base].min(0)), *map(float, xy[:n_base].max(0)))
        centre = (base.min(0) + base.max(0)) / 2
        _check_origin_distance(path, alignment, bounds, centre, max_origin_distance_m)
    pieces = iter(np.split(xy, np.cumsum([len(r) for r in rings])[:-1])) if rings else iter(())

    roads = [_road(osm_id, tags, next(pieces)) for osm_id, tags in road_meta]
    buildings = []
    for (osm_id, tags, _), polys in zip(building_meta, building_rings, strict=True):
        parts = [shapely.Polygon(next(pieces), [next(pieces) for _ in poly[1:]]) for poly in polys]
        geom = parts[0] if len(parts) == 1 else shapely.MultiPolygon(parts)
        buildings.append(Building(osm_id=osm_id, polygon=geom, height=_height(tags), tags=tags))
    features = []
    for (osm_id, name, tags, geometry), polys in zip(feature_meta, feature_rings, strict=True):
        parts = [[next(pieces) for _ in poly] for poly in polys]
        if geometry == "point":
            geom = shapely.Point(parts[0][0][0])
        elif geometry == "line":
            geom = shapely.LineString(parts[0][0])
        else:
            polygons = [shapely.Polygon(p[0], p[1:]) for p in parts]
            geom = polygons[0] if len(polygons) == 1 else shapely.MultiPolygon(polygons)
        features.append(MapFeature(osm_id, name, geom, tags))
        stats.features_by_class[name] = stats.features_by_class.get(name, 0) + 1
    stats.roads = len(roads)
    for road in roads:
        stats.roads_by_class[road.highway] = stats.roads_by_class.get(road.highway, 0) + 1
    stats.buildings_from_ways = sum(1 for _, _, rel in building_meta if not rel)
    stats.buildings_from_relations = sum(1 for _, _, rel in building_meta if rel)
    return OSMMap(roads, buildings, stats, alignment, bounds, source=str(path), features=features)


def _way_feature(way, fc: FeatureClass, stats: OSMStats, skip_underground: bool, meta, rings) -> None:
    """Keep a way of a feature class: a line as it is, an area if its ring is closed."""
    tags = dict(way.tags)
    if skip_underground and _is_underground(tags):
        stats.skipped_features_underground += 1
        return
    nodes = way.nodes
    if (fc.geometry == "area" and not way.is_closed()) or not all(n.location.valid() for n in nodes):
        stats.dropped_features += 1
        return
    coords = [(n.lon, n.lat) for n in nodes]
    if len(coords) < (4 if fc.geometry == "area" else 2):
        return
    meta.append((way.id, fc.name, tags, fc.geometry))
    rings.append([[coords]])


def _check_origin_distance(
    path: Path,
    alignment: Alignment,
    bounds: tuple[float, float, float, float],
    centre_lonlat: np.ndarray,
    limit_m: float,
) -> None:
    """Refuse an origin farther than ``limit_m`` from the data's bounding box (offset excluded)."""
    dx, dy = alignment.offset_m
    xmin, ymin, xmax, ymax = bounds[0] - dx, bounds[1] - dy, bounds[2] - dx, bounds[3] - dy
    gap = math.hypot(max(xmin, 0.0, -xmax), max(ymin, 0.0, -ymax))
    if gap > limit_m:
        lon, lat = centre_lonlat
        raise InputError(
            f"{path}: origin '{alignment.name}' ({alignment.lat0:.6f}, {alignment.lon0:.6f}) is {gap / 1000:.0f} km "
            f"from the data (centred at {lat:.6f}, {lon:.6f}); pick the origin of the city this extract covers"
        )
