"""The true 3D world of a synthetic dataset, built from OSM-like roads and buildings (ENU metres).

Roads become drivable surfaces (centrelines buffered to a width from the ``width`` / ``lanes`` tags
or a per-class default), lane markings, sidewalks and terrain; buildings become extruded walls. Parked
cars line the kerbs as occluders. Map features (``holo.osm.classes.FEATURE_CLASSES``) become what
stands on the ground (trees, poles, barriers: meshes) and what is painted on it (grass, parking lots
with their bays, footways, zebra crossings). Everything lies on the flat ground z = 0, which lets the
renderer intersect the ground analytically and keep meshes for what stands on it.
"""

from __future__ import annotations

import itertools
import math
from dataclasses import dataclass, field

import networkx as nx
import numpy as np
import shapely
from shapely.ops import substring

from holo.errors import InputError
from holo.osm.types import Building, MapFeature, Road
from holo.synth.features import feature_world
from holo.synth.scene import CLASSES, Props, WorldConfig

__all__ = ["CLASSES", "Props", "World", "WorldConfig", "build_world"]

#: Default total carriageway width (m) per OSM highway class when neither `width` nor `lanes` is set.
DEFAULT_ROAD_WIDTH: dict[str, float] = {
    "trunk": 14.0,
    "primary": 12.0,
    "secondary": 10.0,
    "tertiary": 8.0,
    "unclassified": 6.0,
    "residential": 6.5,
    "living_street": 5.0,
    "road": 6.0,
    "trunk_link": 6.5,
    "primary_link": 6.5,
    "secondary_link": 6.0,
    "tertiary_link": 6.0,
}

#: Speed limits (m/s) the ego and traffic aim for per class.
SPEED_LIMIT: dict[str, float] = {
    "trunk": 16.7,
    "primary": 13.9,
    "secondary": 13.9,
    "tertiary": 11.1,
    "unclassified": 8.3,
    "residential": 8.3,
    "living_street": 5.6,
    "road": 8.3,
}

#: Car body as (length, width, height, z-base) boxes: body and cabin, centred on the car's origin.
CAR_BOXES = ((4.5, 1.8, 0.8, 0.3), (2.4, 1.6, 0.55, 1.1))


@dataclass
class Walls:
    """Triangle mesh of building walls with per-face data for shading and semantics."""

    vertices: np.ndarray  # [V, 3] float64
    faces: np.ndarray  # [F, 3] int32
    face_building: np.ndarray  # [F] int, index into World.buildings
    face_s0: np.ndarray  # [F] metres along the ring at the edge start (facade texture coordinate)
    face_p0: np.ndarray  # [F, 2] edge start
    face_dir: np.ndarray  # [F, 2] unit edge direction


@dataclass
class World:
    """The true world: map elements, derived surfaces, walls, parked cars and the drivable graph."""

    roads: list[Road]
    buildings: list[Building]
    road_width: np.ndarray  # [R] metres
    drivable: shapely.Geometry
    road_polygons: list[shapely.Polygon]
    junctions: shapely.Geometry
    markings: shapely.Geometry
    sidewalk: shapely.Geometry
    walls: Walls
    parked_cars: np.ndarray  # [P, 3] x, y, yaw
    graph: nx.Graph
    config: WorldConfig = field(default_factory=WorldConfig)
    features: list[MapFeature] = field(default_factory=list)
    props: Props = field(default_factory=lambda: Props.empty())
    #: Ground painted by the features, by kind (``GROUND_FEATURES``): grass, parking lots and their bay
    #: lines, footways, zebra stripes.
    ground_features: dict[str, shapely.Geometry] = field(default_factory=dict)

    @property
    def bounds(self) -> tuple[float, float, float, float]:
        return tuple(
            shapely.union(
                self.drivable.envelope,
                shapely.MultiPolygon(
                    [g for b in self.buildings for g in getattr(b.polygon, "geoms", [b.polygon])]
                ).envelope,
            ).bounds
        )


def road_width(road: Road, cfg: WorldConfig) -> float:
    """Carriageway width from `width`, else `lanes` x lane width, else the class default."""
    if road.width is not None and 2.0 <= road.width <= 40.0:
        return float(road.width)
    if road.lanes is not None and road.lanes > 0:
        return max(road.lanes * cfg.lane_width, 3.0)
    return DEFAULT_ROAD_WIDTH.get(road.highway, 6.0)


def lane_count(road: Road, width: float, cfg: WorldConfig) -> int:
    if road.lanes is not None and road.lanes > 0:
        return int(road.lanes)
    return max(1, round(width / cfg.lane_width))


def _key(p: np.ndarray) -> tuple[float, float]:
    # Shared OSM nodes project to identical floats; rounding guards against last-bit differences.
    return (round(float(p[0]), 3), round(float(p[1]), 3))


def build_graph(roads: list[Road]) -> nx.Graph:
    """Undirected graph of road polyline vertices; edges carry the road index and one-way flag."""
    g = nx.Graph()
    for i, r in enumerate(roads):
        keys = [_key(p) for p in r.coords]
        for a, b in itertools.pairwise(keys):
            if a != b:
                g.add_edge(a, b, road=i, oneway_from=a if r.oneway else None)
    return g


def _dashes(line: shapely.LineString, on: float, off: float) -> list[shapely.LineString]:
    starts = np.arange(0.0, line.length, on + off)
    return [substring(line, s, min(s + on, line.length)) for s in starts]


def _markings(roads: list[Road], widths: np.ndarray, cfg: WorldConfig) -> list[shapely.Geometry]:
    lines: list[shapely.Geometry] = []
    for r, w in zip(roads, widths, strict=True):
        line = r.line
        n = lane_count(r, w, cfg)
        if w >= 6.0:  # edge lines on roads wide enough to carry them
            for side in (-1, 1):
                lines.append(shapely.offset_curve(line, side * (w / 2 - 0.3)))
        if n < 2:
            continue
        lw = w / n
        for k in range(1, n):
            off = -w / 2 + k * lw
            sub = shapely.offset_curve(line, off) if abs(off) > 1e-6 else line
            centre = not r.oneway and abs(off) < 1e-6
            lines.extend([sub] if centre and n >= 4 else _dashes(sub, cfg.dash_on, cfg.dash_off))
    return lines


def _walls(buildings: list[Building]) -> Walls:
    verts, faces, fb, s0, p0, dirs = [], [], [], [], [], []
    nv = 0
    for bi, b in enumerate(buildings):
        polys = getattr(b.polygon, "geoms", [b.polygon])
        for poly in polys:
            for ring in [poly.exterior, *poly.interiors]:
                c = np.asarray(ring.coords)[:, :2]
                a, e = c[:-1], c[1:]
                d = e - a
                ln = np.linalg.norm(d, axis=1)
                ok = ln > 1e-6
                a, e, d, ln = a[ok], e[ok], d[ok], ln[ok]
                if len(a) == 0:
                    continue
                cum = np.concatenate([[0.0], np.cumsum(ln)[:-1]])
                m = len(a)
                h = float(b.height)
                quad = np.concatenate(
                    [
                        np.c_[a, np.zeros(m)],
                        np.c_[e, np.zeros(m)],
                        np.c_[e, np.full(m, h)],
                        np.c_[a, np.full(m, h)],
                    ],
                    axis=1,
                ).reshape(-1, 3)
                base = nv + 4 * np.arange(m)[:, None]
                tri = np.concatenate(
                    [base + np.array([0, 1, 2]), base + np.array([0, 2, 3])], axis=1
                ).reshape(-1, 3)
                verts.append(quad)
                faces.append(tri)
                nv += 4 * m
                fb.append(np.full(2 * m, bi))
                s0.append(np.repeat(cum, 2))
                p0.append(np.repeat(a, 2, axis=0))
                dirs.append(np.repeat(d / ln[:, None], 2, axis=0))
    if not faces:
        z = np.zeros((0, 2))
        return Walls(np.zeros((0, 3)), np.zeros((0, 3), np.int32), np.zeros(0, int), np.zeros(0), z, z)
    return Walls(
        np.concatenate(verts),
        np.concatenate(faces).astype(np.int32),
        np.concatenate(fb),
        np.concatenate(s0),
        np.concatenate(p0),
        np.concatenate(dirs),
    )


def _parked_cars(
    roads: list[Road],
    widths: np.ndarray,
    junctions: shapely.Geometry,
    cfg: WorldConfig,
    rng: np.random.Generator,
) -> np.ndarray:
    cars = []
    for r, w in zip(roads, widths, strict=True):
        if w < cfg.min_parking_road_width or rng.random() > cfg.parked_car_fraction:
            continue
        line = r.line
        for side in (-1, 1):  # half on the kerb, as in dense European streets
            sub = shapely.offset_curve(line, side * (w / 2 + 0.2))
            if sub.is_empty or sub.length < cfg.parked_car_spacing:
                continue
            d = np.arange(cfg.parked_car_spacing / 2, sub.length, cfg.parked_car_spacing)
            d = d[rng.random(len(d)) < cfg.parked_car_fraction]
            if len(d) == 0:
                continue
            pts = shapely.line_interpolate_point(sub, d)
            ahead = shapely.line_interpolate_point(sub, np.minimum(d + 0.5, sub.length))
            xy, xa = shapely.get_coordinates(pts), shapely.get_coordinates(ahead)
            yaw = np.arctan2(xa[:, 1] - xy[:, 1], xa[:, 0] - xy[:, 0])
            keep = ~shapely.intersects(junctions, pts)
            cars.append(np.c_[xy, yaw][keep])
    return np.concatenate(cars) if cars else np.zeros((0, 3))


def car_footprints(cars: np.ndarray) -> np.ndarray:
    """[N] shapely polygons of car bodies at (x, y, yaw)."""
    length, width = CAR_BOXES[0][0], CAR_BOXES[0][1]
    corners = np.array([[1, 1], [-1, 1], [-1, -1], [1, -1]]) * [length / 2, width / 2]
    c, s = np.cos(cars[:, 2]), np.sin(cars[:, 2])
    rot = np.stack([np.stack([c, -s], -1), np.stack([s, c], -1)], -2)
    pts = corners[None] @ rot.transpose(0, 2, 1) + cars[:, None, :2]
    return shapely.polygons(pts)


def build_world(
    roads: list[Road],
    buildings: list[Building],
    seed: int,
    cfg: WorldConfig | None = None,
    features: list[MapFeature] | None = None,
) -> World:
    """Derive the true world from roads, buildings and map features; missing building heights are
    sampled. Features draw their sizes from a stream of their own, so they leave the rest as it was."""
    cfg = cfg or WorldConfig()
    roads = [r for r in roads if len(r.coords) >= 2 and r.line.length > 0.5]
    if not roads:
        raise InputError("the map has no drivable roads (no usable OSM highway ways of the drivable classes)")
    rng = np.random.default_rng(seed)
    widths = np.array([road_width(r, cfg) for r in roads])
    road_polys = list(
        shapely.buffer([r.line for r in roads], widths / 2, cap_style="flat", join_style="round")
    )
    graph = build_graph(roads)
    junction_pts = [n for n, d in graph.degree() if d >= 3]
    junction_r = []
    for n in junction_pts:
        wmax = max(widths[graph.edges[n, m]["road"]] for m in graph.neighbors(n))
        junction_r.append(0.5 * wmax + 2.0)
    junctions = (
        shapely.union_all(shapely.buffer(shapely.points(junction_pts), junction_r))
        if junction_pts
        else (shapely.Polygon())
    )
    # Round caps at junction nodes and dead ends close the gaps flat caps leave between segments.
    node_disks = shapely.buffer(
        shapely.points([p for r in roads for p in (r.coords[0], r.coords[-1])]),
        np.repeat(widths / 2, 2),
    )
    drivable = shapely.union_all([*road_polys, *node_disks]).buffer(0)
    markings = shapely.union_all(
        shapely.buffer(_markings(roads, widths, cfg), cfg.marking_width / 2, cap_style="flat")
    )
    markings = shapely.intersection(shapely.difference(markings, junctions), drivable.buffer(-0.2))
    kept: list[Building] = []
    clear = drivable.buffer(cfg.sidewalk_width)
    shapely.prepare(clear)
    for b in buildings:
        poly = shapely.difference(b.polygon, clear).buffer(0)
        parts = [g for g in getattr(poly, "geoms", [poly]) if g.area >= 15.0]
        if not parts:
            continue
        height = b.height
        if height is None or not math.isfinite(height):
            height = rng.integers(
                cfg.levels_range[0], cfg.levels_range[1] + 1
            ) * cfg.floor_height + rng.uniform(0, 1.5)
        geom = parts[0] if len(parts) == 1 else shapely.MultiPolygon(parts)
        kept.append(Building(b.osm_id, geom, max(float(height), cfg.min_building_height), dict(b.tags)))
    built = shapely.union_all([b.polygon for b in kept]) if kept else shapely.Polygon()
    sidewalk = shapely.difference(shapely.difference(drivable.buffer(cfg.sidewalk_width), drivable), built)
    shapely.prepare(junctions)
    shapely.prepare(built)
    cars = _parked_cars(roads, widths, junctions, cfg, rng)
    kept_features, props, painted, standing = feature_world(
        list(features or []), roads, widths, drivable, built, cfg, np.random.default_rng([seed, 1])
    )
    if len(cars):
        fps = car_footprints(cars)
        free = ~shapely.intersects(built, fps)
        if standing:
            free[shapely.STRtree(standing).query(fps, predicate="intersects")[0]] = False
        cars = cars[free]
    return World(
        roads,
        kept,
        widths,
        drivable,
        road_polys,
        junctions,
        markings,
        sidewalk,
        _walls(kept),
        cars,
        graph,
        cfg,
        kept_features,
        props,
        painted,
    )
