"""Map features of a procedural city: street trees, lamps, traffic lights, crossings, sidewalks, fences
and hedges, parks, front-yard grass and parking lots, placed irregularly (random gaps, jitter, streets
with and without trees) so that one block of a grid can be told from the next.

Every feature carries OSM tags its class (``holo.osm.classes.FEATURE_CLASSES``) matches; a share of them
is ``mapped=False`` (OSM is incomplete, street furniture most of all). No feature overlaps a building,
no tree or pole stands on a carriageway. The placement draws from a random stream of its own, so the
streets and buildings of a seed stay what they were without features.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import shapely

from holo.osm.types import Building, MapFeature, Road
from holo.synth.world import WorldConfig, road_width

#: Nearest two trees or poles stand (m).
POINT_SPACING = 2.0
#: Where street furniture stands across the sidewalk: metres beyond the carriageway's edge.
TREE_OFFSET = 1.6
LAMP_OFFSET = 0.8


@dataclass(frozen=True)
class FeatureLayout:
    """How a procedural city places its map features: shares are probabilities, pairs (low, high) ranges.
    The defaults are the ``dense`` preset's."""

    street_trees: float = 0.25  # street sides lined with trees
    tree_spacing: tuple[float, float] = (7.0, 13.0)  # between street trees, drawn per tree
    tree_gap: float = 0.2  # slots of a tree-lined side left empty (runs of 2-4 at times)
    yard_trees: float = 0.0  # mean trees per house lot (front and back yard)
    park_tree_area: float = 150.0  # square metres of park per tree
    lamp_spacing: tuple[float, float] = (25.0, 40.0)
    lamp_missing: float = 0.15
    lamps_both_sides: float = 0.3  # residential streets lit from both sides (arterials always are)
    signals: float = 0.5  # arterial junctions with traffic lights
    crossings: float = 0.35  # junctions with zebra crossings (signalled ones: twice as likely)
    fences: float = 0.0  # boundaries between lots with a fence or hedge
    front_barriers: float = 0.0  # lots with a hedge or fence along the street
    hedge_share: float = 0.4  # of the barriers, hedges (the others: fences)
    front_grass: bool = False  # house lots' front yards as landuse=grass
    park_blocks: float = 0.05  # blocks left as a park (their buildings are not built)
    empty_lot_park: float = 0.3  # empty lots that are parks
    empty_lot_parking: float = 0.3  # empty lots that are surface parking lots
    lot_parking: float = 0.0  # built lots with a parking lot between the building and the street
    unmapped_street: float = 0.3  # trees and poles missing from the OSM map
    unmapped_other: float = 0.1  # other features missing from it

    def __post_init__(self) -> None:
        for name in (
            "street_trees",
            "tree_gap",
            "lamp_missing",
            "lamps_both_sides",
            "signals",
            "crossings",
            "fences",
            "front_barriers",
            "hedge_share",
            "park_blocks",
            "empty_lot_park",
            "empty_lot_parking",
            "lot_parking",
            "unmapped_street",
            "unmapped_other",
        ):
            if not 0.0 <= getattr(self, name) <= 1.0:
                raise ValueError(f"procedural features: {name} must be in [0, 1], got {getattr(self, name)}")
        if self.empty_lot_park + self.empty_lot_parking > 1.0:
            raise ValueError("procedural features: empty_lot_park + empty_lot_parking must be <= 1")
        for name in ("tree_spacing", "lamp_spacing"):
            lo, hi = getattr(self, name)
            if not 0 < lo <= hi:
                raise ValueError(f"procedural features: {name} must be 0 < low <= high, got {(lo, hi)}")
        if self.yard_trees < 0 or self.park_tree_area <= 0:
            raise ValueError("procedural features: yard_trees must be >= 0 and park_tree_area > 0")


@dataclass
class Lot:
    """A building lot of a block: its cell (the outer ones reach the street), its building (None: an
    empty lot) and the direction its front faces (unit vector towards the street, None: inside)."""

    cell: shapely.Polygon
    building: shapely.Polygon | None
    front: tuple[float, float] | None
    block: int


def _linework(geom: shapely.Geometry) -> list[shapely.LineString]:
    """The lines of any geometry (collections, multi-lines, stray points dropped), merged end to end."""
    parts = [
        g for g in shapely.get_parts(shapely.get_parts(geom)) if g.geom_type == "LineString" and g.length > 0
    ]
    if len(parts) > 1:
        parts = list(shapely.get_parts(shapely.line_merge(shapely.MultiLineString(parts))))
    return parts


def _polygonal(geom: shapely.Geometry) -> shapely.Geometry:
    """The polygons of any geometry (the slivers of lines and points an intersection leaves dropped)."""
    polys = [g for g in shapely.get_parts(shapely.get_parts(geom)) if g.geom_type == "Polygon" and g.area > 0]
    if not polys:
        return shapely.Polygon()
    return polys[0] if len(polys) == 1 else shapely.MultiPolygon(polys)


class _Spacer:
    """Points kept at least ``d`` apart (a hash grid of accepted points)."""

    def __init__(self, d: float) -> None:
        self.d = d
        self.cells: dict[tuple[int, int], list[np.ndarray]] = {}

    def take(self, p: np.ndarray) -> bool:
        i, j = int(np.floor(p[0] / self.d)), int(np.floor(p[1] / self.d))
        for di in (-1, 0, 1):
            for dj in (-1, 0, 1):
                for q in self.cells.get((i + di, j + dj), ()):
                    if np.hypot(*(p - q)) < self.d:
                        return False
        self.cells.setdefault((i, j), []).append(p)
        return True


class _Placer:
    def __init__(
        self,
        roads: list[Road],
        buildings: list[Building],
        layout: FeatureLayout,
        rng: np.random.Generator,
        wcfg: WorldConfig,
    ) -> None:
        self.roads, self.layout, self.rng, self.wcfg = roads, layout, rng, wcfg
        self.widths = np.array([road_width(r, wcfg) for r in roads])
        self.carriage = [r.line.buffer(w / 2) for r, w in zip(roads, self.widths, strict=True)]
        self.carriageway = shapely.union_all(self.carriage)
        self.carriage_tree = shapely.STRtree(self.carriage)
        sw = wcfg.sidewalk_width
        self.street_parts = [r.line.buffer(w / 2 + sw) for r, w in zip(roads, self.widths, strict=True)]
        self.street = shapely.union_all(self.street_parts)
        self.built = shapely.union_all([b.polygon for b in buildings]) if buildings else shapely.Polygon()
        # Lines and areas keep 0.5 m off the buildings.
        self.off_built_parts = [b.polygon.buffer(0.5) for b in buildings]
        self.index = {
            "street": (shapely.STRtree(self.street_parts), self.street_parts),
            "built": (shapely.STRtree(self.off_built_parts), self.off_built_parts),
        }
        for g in (self.carriageway, self.street, self.built):
            shapely.prepare(g)
        self.spacer = _Spacer(POINT_SPACING)
        self.out: list[MapFeature] = []

    # -- bookkeeping --------------------------------------------------------------------------------
    def minus(self, geom: shapely.Geometry, *what: str) -> shapely.Geometry:
        """``geom`` less the streets (carriageway and sidewalk) and/or the buildings' surroundings; only
        the parts near ``geom`` take part in the overlay, which keeps it fast."""
        for name in what:
            index, parts = self.index[name]
            near = index.query(geom)
            if len(near):
                geom = shapely.difference(geom, shapely.union_all([parts[k] for k in near]))
        return geom

    def add(self, cls: str, geom: shapely.Geometry, tags: dict[str, str]) -> None:
        street = cls in ("tree", "pole")
        unmapped = self.layout.unmapped_street if street else self.layout.unmapped_other
        mapped = bool(self.rng.random() >= unmapped)
        self.out.append(MapFeature(len(self.out) + 1, cls, geom, tags, mapped))

    def point(self, cls: str, p: np.ndarray, tags: dict[str, str], building_clear: float) -> bool:
        """Add a tree or pole at ``p`` unless it is near a carriageway, a building or another point."""
        pt = shapely.Point(p)
        if (
            self.carriageway.distance(pt) < self.wcfg.kerb_clearance
            or self.built.distance(pt) < building_clear
        ):
            return False
        if not self.spacer.take(np.asarray(p, float)):
            return False
        self.add(cls, pt, tags)
        return True

    def line(self, cls: str, geom: shapely.Geometry, tags: dict[str, str], min_len: float = 3.0) -> None:
        """Add the line work of ``geom`` off the buildings, merged into ways of ``min_len`` or more."""
        for part in _linework(self.minus(geom, "built")):
            if part.length >= min_len:
                self.add(cls, shapely.set_precision(part, 0.01), dict(tags))

    def area(self, cls: str, geom: shapely.Geometry, tags: dict[str, str], min_area: float = 15.0) -> list:
        """Add the parts of ``geom`` off the streets and buildings as hole-free areas (closed ways) of
        ``min_area`` or more; returns them."""
        geom = self.minus(geom, "built", "street").buffer(0)
        parts = []
        for part in getattr(geom, "geoms", [geom]):
            if part.geom_type == "Polygon" and part.area >= min_area:
                poly = shapely.Polygon(part.exterior)  # closed ways: holes are not kept
                poly = self.minus(poly, "built")
                if poly.geom_type == "Polygon" and poly.area >= min_area:
                    poly = shapely.set_precision(poly, 0.01)
                    if poly.geom_type == "Polygon" and not poly.is_empty and not poly.interiors:
                        self.add(cls, poly, dict(tags))
                        parts.append(poly)
        return parts

    def scatter_trees(self, region: shapely.Geometry, n: int, building_clear: float = 2.5) -> None:
        """Up to ``n`` trees at random inside ``region``, 1 m inside its edge."""
        inner = region.buffer(-1.0)
        if n <= 0 or inner.is_empty:
            return
        x0, y0, x1, y1 = inner.bounds
        shapely.prepare(inner)
        placed = 0
        for _ in range(8 * n):
            p = self.rng.uniform([x0, y0], [x1, y1])
            if shapely.contains_xy(inner, *p) and self.point("tree", p, {"natural": "tree"}, building_clear):
                placed += 1
                if placed == n:
                    return

    # -- along the streets --------------------------------------------------------------------------
    def _others(self, i: int, extra: float) -> shapely.Geometry:
        """The other streets' carriageways near street ``i``, grown by ``extra``."""
        reach = self.roads[i].line.buffer(self.widths[i] / 2 + extra + 30.0)
        near = [k for k in self.carriage_tree.query(reach) if k != i]
        g = shapely.union_all([self.roads[k].line.buffer(self.widths[k] / 2 + extra) for k in near])
        g = g if near else shapely.Polygon()
        shapely.prepare(g)
        return g

    def _slots(self, line: shapely.LineString, spacing: tuple[float, float]) -> np.ndarray:
        d, out = self.rng.uniform(0, spacing[1]), []
        while d < line.length:
            out.append(d)
            d += self.rng.uniform(*spacing)
        return np.asarray(out)

    def street_side(self, i: int) -> None:
        lay, r, w = self.layout, self.roads[i], self.widths[i]
        sw = self.wcfg.sidewalk_width
        others = self._others(i, sw + 0.5)  # the crossing streets' sidewalks, and half a metre
        arterial = r.highway != "residential"
        lamp_sides = (
            [-1, 1]
            if arterial or self.rng.random() < lay.lamps_both_sides
            else [int(self.rng.choice([-1, 1]))]
        )
        for side in (-1, 1):
            # Sidewalk: the footway along the kerb, ending where the crossing street's sidewalk begins.
            walk = shapely.offset_curve(r.line, side * (w / 2 + sw / 2))
            walk = shapely.difference(walk, others)
            self.line("footway", walk, {"highway": "footway", "footway": "sidewalk"}, min_len=5.0)
            # Street trees: on some sides only, with random spacing, lateral jitter and gaps.
            if self.rng.random() < lay.street_trees:
                kerb = shapely.offset_curve(r.line, side * (w / 2 + TREE_OFFSET))
                skip = 0
                for d in self._slots(kerb, lay.tree_spacing):
                    if skip > 0:
                        skip -= 1
                        continue
                    if self.rng.random() < lay.tree_gap:
                        skip = int(self.rng.integers(1, 4)) if self.rng.random() < 0.3 else 0
                        continue
                    p = np.asarray(kerb.interpolate(d).coords[0]) + self.rng.normal(0, 0.15, 2)
                    if others.distance(shapely.Point(p)) < 0.5:
                        continue
                    self.point("tree", p, {"natural": "tree"}, 1.5)
            # Street lamps by the kerb, some missing.
            if side in lamp_sides:
                kerb = shapely.offset_curve(r.line, side * (w / 2 + LAMP_OFFSET))
                for d in self._slots(kerb, lay.lamp_spacing):
                    if self.rng.random() < lay.lamp_missing:
                        continue
                    p = np.asarray(kerb.interpolate(d).coords[0])
                    if others.intersects(shapely.Point(p)):
                        continue
                    self.point("pole", p, {"highway": "street_lamp"}, 0.5)

    def junctions(self) -> None:
        """Traffic lights on the kerb of some arterial junctions' approaches, zebra crossings on some
        approaches of some junctions."""
        lay = self.layout
        ends: dict[tuple[float, float], list[tuple[int, int]]] = {}
        for i, r in enumerate(self.roads):
            for end in (0, -1):
                ends.setdefault(tuple(np.round(r.coords[end], 3)), []).append((i, end))
        for inc in ends.values():
            if len(inc) < 3:
                continue
            wmax = max(self.widths[i] for i, _ in inc)
            arterial = any(self.roads[i].highway != "residential" for i, _ in inc)
            signalled = arterial and self.rng.random() < lay.signals
            zebra = self.rng.random() < min(1.0, lay.crossings * (2 if signalled else 1))
            for i, end in inc:
                line, w = self.roads[i].line, self.widths[i]
                ahead = line if end == 0 else line.reverse()  # from the junction outwards
                if signalled and self.rng.random() < 0.85:
                    d = wmax / 2 + 1.0 + self.rng.uniform(0.0, 1.0)
                    a = np.asarray(ahead.interpolate(d).coords[0])
                    b = np.asarray(ahead.interpolate(d + 0.5).coords[0])
                    t = (b - a) / max(np.hypot(*(b - a)), 1e-9)
                    right_of_arrivals = np.array([-t[1], t[0]])  # arriving cars drive along -t
                    p = a + right_of_arrivals * (w / 2 + LAMP_OFFSET + 0.3)
                    self.point("pole", p, {"highway": "traffic_signals"}, 0.5)
                if zebra and self.rng.random() < 0.6:
                    d = wmax / 2 + 2.0 + 1.5 + self.rng.uniform(0.0, 2.0)
                    if d < line.length / 2:
                        p = ahead.interpolate(d)
                        tags = {"highway": "crossing", "crossing": "marked", "crossing:markings": "zebra"}
                        self.add("crossing", p, tags)

    # -- in the blocks ------------------------------------------------------------------------------
    def park(self, region: shapely.Geometry) -> None:
        for poly in self.area("green", region, {"leisure": "park"}, min_area=150.0):
            # A path across the park between two points of its edge, bent through its middle.
            ring = poly.exterior
            s0 = self.rng.uniform(0, ring.length)
            s1 = (s0 + ring.length * self.rng.uniform(0.35, 0.65)) % ring.length
            a, b = np.asarray(ring.interpolate(s0).coords[0]), np.asarray(ring.interpolate(s1).coords[0])
            mid = np.asarray(poly.centroid.coords[0]) + self.rng.normal(0, 0.1 * np.sqrt(poly.area), 2)
            path = shapely.intersection(shapely.LineString([a, mid, b]), poly.buffer(-0.5))
            self.line("footway", path, {"highway": "footway"}, min_len=8.0)
            n = int(self.rng.poisson(poly.area / self.layout.park_tree_area))
            self.scatter_trees(shapely.difference(poly, path.buffer(2.0)), n)

    def lots(self, lots: list[Lot], yard: shapely.Geometry) -> None:
        """Front and back yards, trees in them, fences between lots and along the street, parks and
        parking lots on empty lots."""
        lay = self.layout
        shapely.prepare(yard)
        regions = [_polygonal(shapely.intersection(lot.cell, yard)) for lot in lots]
        fronts: list[shapely.Geometry] = []
        empty_park, empty_parking = [], []
        for lot, region in zip(lots, regions, strict=True):
            fb = lot.building
            if region.is_empty:
                fronts.append(shapely.Polygon())
                continue
            if fb is None:
                u = self.rng.random()
                if u < lay.empty_lot_park:
                    empty_park.append(region)
                elif u < lay.empty_lot_park + lay.empty_lot_parking:
                    empty_parking.append(region)
                fronts.append(shapely.Polygon())
                continue
            front = back = shapely.Polygon()
            if lot.front is not None:
                f = np.asarray(lot.front)
                # The half-planes in front of and behind the building's street face.
                proj = shapely.get_coordinates(fb.exterior) @ f
                big = 1e4
                n = np.array([-f[1], f[0]])
                front_plane = shapely.Polygon(
                    [
                        f * (proj.max() + 0.3) + n * big,
                        f * (proj.max() + 0.3) - n * big,
                        f * big - n * big,
                        f * big + n * big,
                    ]
                )
                back_plane = shapely.Polygon(
                    [
                        f * (proj.min() - 0.3) + n * big,
                        f * (proj.min() - 0.3) - n * big,
                        -f * big - n * big,
                        -f * big + n * big,
                    ]
                )
                front = _polygonal(shapely.intersection(region, front_plane))
                back = _polygonal(shapely.intersection(region, back_plane))
            fronts.append(front)
            if lay.front_grass and front.area > 15:
                self.area("green", front, {"landuse": "grass"})
            if lay.yard_trees > 0:
                n = int(self.rng.poisson(lay.yard_trees))
                k = int(self.rng.binomial(n, 0.4))
                self.scatter_trees(front, k)
                self.scatter_trees(back, n - k)
            if lot.front is not None and self.rng.random() < lay.lot_parking:
                self.area(
                    "parking", front.buffer(-1.0), {"amenity": "parking", "parking": "surface"}, min_area=60.0
                )
            if lot.front is not None and self.rng.random() < lay.front_barriers:
                # Along the street, with a gap for the drive.
                edge = shapely.intersection(region.boundary, self.street.buffer(0.6))
                if not edge.is_empty and edge.length > 6:
                    c = edge.interpolate(self.rng.uniform(0.2, 0.8) * edge.length)
                    edge = shapely.difference(edge, c.buffer(2.0))
                    self.line("barrier", edge, self._barrier_tags())
        # Fences and hedges between neighbouring lots, from the houses' front line back.
        tree = shapely.STRtree(regions)
        pairs = tree.query(regions, predicate="touches")
        front_zone = shapely.union_all([f.buffer(0.1) for f in fronts if not f.is_empty]) if fronts else None
        for i, j in zip(*pairs, strict=True):
            if i >= j or regions[i].is_empty or regions[j].is_empty:
                continue
            shared = shapely.intersection(regions[i].boundary, regions[j].boundary)
            if shared.is_empty or shared.length < 3.0 or self.rng.random() >= lay.fences:
                continue
            if front_zone is not None and not front_zone.is_empty:
                shared = shapely.difference(shared, front_zone)
            self.line("barrier", shared, self._barrier_tags())
        for region in empty_park:
            self.park(region)
        for region in empty_parking:
            self.area(
                "parking", region.buffer(-0.5), {"amenity": "parking", "parking": "surface"}, min_area=100.0
            )

    def _barrier_tags(self) -> dict[str, str]:
        return {"barrier": "hedge" if self.rng.random() < self.layout.hedge_share else "fence"}


def place_features(
    roads: list[Road],
    buildings: list[Building],
    lots: list[Lot],
    park_blocks: list[shapely.Polygon],
    layout: FeatureLayout,
    rng: np.random.Generator,
    wcfg: WorldConfig | None = None,
) -> list[MapFeature]:
    """The map features of a procedural city with these roads, buildings and lots."""
    p = _Placer(roads, buildings, layout, rng, wcfg or WorldConfig())
    # Parks first: their trees and paths take room before the streets' furniture.
    for region in park_blocks:
        p.park(p.minus(region, "street"))
    p.junctions()
    for i in range(len(roads)):
        p.street_side(i)
    yard = (
        shapely.difference(shapely.union_all([lot.cell for lot in lots]), p.street)
        if lots
        else shapely.Polygon()
    )
    by_block: dict[int, list[Lot]] = {}
    for lot in lots:
        by_block.setdefault(lot.block, []).append(lot)
    for block_lots in by_block.values():
        p.lots(block_lots, yard)
    return p.out
