"""Map features in the true world: where each stands, the meshes of trees, poles and barriers, and the
ground they paint (grass, parking lots with bay lines, footways, zebra crossings).

A feature (``holo.osm.types.MapFeature``) keeps its map geometry; ``feature_world`` derives what the
renderer draws from it. A tree or pole on the carriageway (real OSM puts traffic-signal nodes on the
road way) moves to the kerb, one inside a building is left out; barriers stop short of the carriageway.
"""

from __future__ import annotations

import functools
from dataclasses import replace

import numpy as np
import shapely

from holo.osm.types import MapFeature, Road
from holo.synth.scene import CLASSES, Props, WorldConfig

#: Ground kinds a feature paints, in painting order, with the class each is drawn as. Footways are
#: paved like the sidewalk; bay lines are paint like lane markings. Roads and sidewalks are drawn over
#: the first four, crossings over the road.
GROUND_FEATURES: dict[str, str] = {
    "grass": "grass",
    "parking": "parking",
    "parking_bays": "lane_marking",
    "footway": "sidewalk",
    "crossing": "crossing",
}

#: (height, thickness) in metres of a barrier by its ``barrier`` tag; others are drawn as fences.
BARRIER_SIZE: dict[str, tuple[float, float]] = {
    "fence": (1.2, 0.06),
    "hedge": (1.5, 0.7),
    "wall": (1.8, 0.25),
    "retaining_wall": (1.0, 0.3),
    "guard_rail": (0.75, 0.1),
    "kerb": (0.15, 0.15),
    "city_wall": (4.0, 1.0),
}
_BARRIER_ALBEDO: dict[str, tuple[float, float, float]] = {
    "fence": (0.32, 0.27, 0.2),
    "hedge": (0.04, 0.11, 0.03),
    "wall": (0.5, 0.46, 0.4),
    "retaining_wall": (0.42, 0.4, 0.37),
    "guard_rail": (0.55, 0.55, 0.56),
    "kerb": (0.42, 0.41, 0.4),
    "city_wall": (0.45, 0.4, 0.33),
}
_TRUNK = (0.12, 0.08, 0.05)
_CROWN = (0.06, 0.15, 0.04)
_POLE = (0.3, 0.3, 0.31)
_LAMP_HEAD = (0.6, 0.6, 0.56)
_SIGNAL_HEAD = (0.03, 0.03, 0.03)
TRUNK_RADIUS = 0.15
POLE_RADIUS = 0.1
#: (length, width, height) of a street lamp's head and a traffic light's signal head (m).
LAMP_HEAD = (0.7, 0.25, 0.18)
SIGNAL_HEAD = (0.3, 0.3, 0.9)
SIGNAL_HEIGHT = (4.0, 5.0)
UTILITY_POLE_HEIGHT = (7.0, 9.0)
#: Zebra stripes: width and gap across the road, length along it (m).
STRIPE = (0.5, 0.5, 3.0)
#: Parking bays: width, depth and the aisle between two rows of bays (m); paint width of a bay line.
BAY = (2.5, 5.0, 6.0, 0.12)


@functools.cache
def _cylinder(n: int = 8) -> tuple[np.ndarray, np.ndarray]:
    """Side faces of a unit-radius cylinder from z = 0 to 1 (no caps: the tops are never seen)."""
    a = 2 * np.pi * np.arange(n) / n
    ring = np.c_[np.cos(a), np.sin(a)]
    v = np.concatenate([np.c_[ring, np.zeros(n)], np.c_[ring, np.ones(n)]])
    k, k1 = np.arange(n), (np.arange(n) + 1) % n
    f = np.concatenate([np.c_[k, k1, n + k1], np.c_[k, n + k1, n + k]])
    return v, f


@functools.cache
def _box() -> tuple[np.ndarray, np.ndarray]:
    """A unit box centred on the origin in x and y, from z = 0 to 1."""
    v = np.array([[x, y, z] for x in (-0.5, 0.5) for y in (-0.5, 0.5) for z in (0.0, 1.0)])
    quads = [[0, 1, 3, 2], [4, 6, 7, 5], [0, 4, 5, 1], [2, 3, 7, 6], [0, 2, 6, 4], [1, 5, 7, 3]]
    f = np.array([t for a, b, c, d in quads for t in ([a, b, c], [a, c, d])])
    return v, f


@functools.cache
def _sphere() -> tuple[np.ndarray, np.ndarray]:
    """A unit icosphere: the icosahedron with each face cut in four (42 vertices, 80 faces)."""
    g = (1 + 5**0.5) / 2
    v = [[-1, g, 0], [1, g, 0], [-1, -g, 0], [1, -g, 0], [0, -1, g], [0, 1, g]]
    v += [[0, -1, -g], [0, 1, -g], [g, 0, -1], [g, 0, 1], [-g, 0, -1], [-g, 0, 1]]
    faces = [[0, 11, 5], [0, 5, 1], [0, 1, 7], [0, 7, 10], [0, 10, 11], [1, 5, 9], [5, 11, 4], [11, 10, 2]]
    faces += [[10, 7, 6], [7, 1, 8], [3, 9, 4], [3, 4, 2], [3, 2, 6], [3, 6, 8], [3, 8, 9], [4, 9, 5]]
    faces += [[2, 4, 11], [6, 2, 10], [8, 6, 7], [9, 8, 1]]
    verts = [np.asarray(p, float) / np.linalg.norm(p) for p in v]
    mids: dict[tuple[int, int], int] = {}

    def mid(a: int, b: int) -> int:
        key = (min(a, b), max(a, b))
        if key not in mids:
            m = verts[a] + verts[b]
            verts.append(m / np.linalg.norm(m))
            mids[key] = len(verts) - 1
        return mids[key]

    out = []
    for a, b, c in faces:
        ab, bc, ca = mid(a, b), mid(b, c), mid(c, a)
        out += [[a, ab, ca], [b, bc, ab], [c, ca, bc], [ab, bc, ca]]
    return np.array(verts), np.array(out)


class _MeshBuilder:
    """Instances of template meshes, each with one class, albedo and glow for all its faces."""

    def __init__(self) -> None:
        self.verts: list[np.ndarray] = []
        self.faces: list[np.ndarray] = []
        self.cls: list[np.ndarray] = []
        self.albedo: list[np.ndarray] = []
        self.glow: list[np.ndarray] = []
        self.nv = 0

    def add(self, template, verts: np.ndarray, cls: str, albedo, glow: bool = False) -> None:
        """``verts`` [N, V, 3]: N instances of ``template``'s faces; ``albedo`` [3] or [N, 3]."""
        n, nv = verts.shape[:2]
        if n == 0:
            return
        tf = template[1]
        self.verts.append(verts.reshape(-1, 3))
        self.faces.append((tf[None] + (self.nv + nv * np.arange(n))[:, None, None]).reshape(-1, 3))
        self.nv += n * nv
        nf = len(tf)
        self.cls.append(np.full(n * nf, CLASSES[cls], np.uint8))
        self.albedo.append(np.repeat(np.broadcast_to(np.asarray(albedo, np.float32), (n, 3)), nf, axis=0))
        self.glow.append(np.full(n * nf, glow))

    def build(self) -> Props:
        if not self.faces:
            return Props.empty()
        return Props(
            np.concatenate(self.verts),
            np.concatenate(self.faces).astype(np.int32),
            np.concatenate(self.cls),
            np.concatenate(self.albedo).astype(np.float32),
            np.concatenate(self.glow),
        )


def _place(base: np.ndarray, scale: np.ndarray, yaw: np.ndarray, at: np.ndarray) -> np.ndarray:
    """[N, V, 3] vertices ``base`` ([V, 3] shared or [N, V, 3]) scaled per axis ([N, 3]), turned by
    ``yaw`` [N] about z and moved to ``at`` [N, 3]."""
    v = np.asarray(base) * scale[:, None, :]
    c, s = np.cos(yaw)[:, None], np.sin(yaw)[:, None]
    x, y = v[..., 0] * c - v[..., 1] * s, v[..., 0] * s + v[..., 1] * c
    return np.stack([x, y, v[..., 2]], -1) + at[:, None, :]


def _float_tag(tags: dict[str, str], key: str) -> float | None:
    try:
        v = float(str(tags.get(key, "")).split()[0])
    except (ValueError, IndexError):
        return None
    return v if np.isfinite(v) and v > 0 else None


def _off_carriageway(
    pts: list[MapFeature], drivable: shapely.Geometry, built: shapely.Geometry, clearance: float
) -> list[MapFeature | None]:
    """Point features moved off the carriageway to ``clearance`` beyond its edge; None for one that
    lands inside a building or finds no room."""
    if not pts:
        return []
    xy = np.array([f.geometry.coords[0][:2] for f in pts])
    shapely.prepare(drivable)
    shapely.prepare(built)
    near = shapely.dwithin(drivable, shapely.points(xy), clearance)
    edge = drivable.boundary
    out = []
    for f, p, n in zip(pts, xy, near, strict=True):
        if n:
            pt = shapely.Point(p)
            q = np.asarray(shapely.shortest_line(pt, edge).coords[1])
            inside = drivable.covers(pt)
            d = (q - p) if inside else (p - q)
            ln = float(np.hypot(*d))
            if ln < 1e-6:  # on the edge itself: leave along the local outward normal
                probe = shapely.Point(q + np.array([1e-3, 0.0]))
                d, ln = (np.array([1.0, 0.0]) if not drivable.covers(probe) else np.array([-1.0, 0.0])), 1.0
            p = q + d / ln * clearance
            if drivable.distance(shapely.Point(p)) < 0.9 * clearance:
                out.append(None)
                continue
            f = replace(f, geometry=shapely.Point(p))
        out.append(None if built.contains(f.geometry) else f)
    return out


def _stripes(
    crossings: list[MapFeature], roads: list[Road], widths: np.ndarray, drivable: shapely.Geometry
) -> shapely.Geometry:
    """Zebra stripes of marked crossings: bars along the nearest road, side by side across its width."""
    pts = [
        f.geometry
        for f in crossings
        if f.tags.get("highway") == "crossing" and f.tags.get("crossing") not in ("unmarked", "no")
    ]
    if not pts or not roads:
        return shapely.Polygon()
    lines = [r.line for r in roads]
    tree = shapely.STRtree(lines)
    idx = tree.nearest(pts)
    bars = []
    wide, gap, along = STRIPE
    for p, i in zip(pts, idx, strict=True):
        line, w = lines[i], float(widths[i])
        if line.distance(p) > w / 2 + 1.0:
            continue
        s = line.project(p)
        c = np.asarray(line.interpolate(s).coords[0])
        a = np.asarray(line.interpolate(max(s - 0.5, 0.0)).coords[0])
        b = np.asarray(line.interpolate(min(s + 0.5, line.length)).coords[0])
        t = (b - a) / max(np.hypot(*(b - a)), 1e-9)
        n = np.array([-t[1], t[0]])
        half = w / 2 - 0.3
        m = c + n * np.arange(-half + wide / 2, half - wide / 2 + 1e-6, wide + gap)[:, None]
        corner = np.array([t * along / 2 + n * wide / 2, -t * along / 2 + n * wide / 2])
        bars.append(np.stack([m + corner[0], m + corner[1], m - corner[0], m - corner[1]], 1))
    if not bars:
        return shapely.Polygon()
    polys = shapely.polygons(np.concatenate(bars))
    shapely.prepare(drivable)
    inside = shapely.contains(drivable, polys)  # the prepared geometry comes first
    polys[~inside] = shapely.intersection(polys[~inside], drivable)
    return shapely.union_all(polys)


def parking_bays(area: shapely.Geometry) -> shapely.Geometry:
    """Painted bay lines of a surface parking lot: double rows of 2.5 x 5 m bays along its long side,
    6 m aisles between them."""
    wide, deep, aisle, paint = BAY
    out = []
    for poly in getattr(area, "geoms", [area]):
        if poly.is_empty or poly.area < wide * deep * 2:
            continue
        rect = np.asarray(shapely.oriented_envelope(poly).exterior.coords)[:4]
        e1, e2 = rect[1] - rect[0], rect[3] - rect[0]
        if np.hypot(*e1) < np.hypot(*e2):
            e1, e2 = e2, e1
        l1, l2 = np.hypot(*e1), np.hypot(*e2)
        if l2 < deep:
            continue
        u, v = e1 / l1, e2 / l2
        o = rect[0]
        segs = []
        for r0 in np.arange(0.0, l2 - deep + 1e-6, 2 * deep + aisle):
            rows = [r0] if r0 + 2 * deep > l2 else [r0, r0 + deep]
            for rr in rows:
                for x in np.arange(0.0, l1 + 1e-6, wide):
                    segs.append([o + u * x + v * rr, o + u * x + v * (rr + deep)])
            top = rows[-1] + deep
            segs.append([o + v * top, o + u * l1 + v * top])  # the bays' back line
        if segs:
            paint_lines = shapely.MultiLineString(list(np.array(segs))).buffer(paint / 2, cap_style="flat")
            out.append(shapely.intersection(paint_lines, poly.buffer(-0.3)))
    return shapely.union_all(out) if out else shapely.Polygon()


def _by_width(paths: list[MapFeature]) -> dict[float, list[shapely.LineString]]:
    """Footway lines by their paved width: the ``width`` tag, else the class's 2 m."""
    out: dict[float, list[shapely.LineString]] = {}
    for f in paths:
        width = _float_tag(f.tags, "width") or 2.0
        out.setdefault(width, []).extend(g for g in getattr(f.geometry, "geoms", [f.geometry]))
    return out


def _points(fs: list[MapFeature]) -> np.ndarray:
    return np.array([f.geometry.coords[0][:2] for f in fs]).reshape(-1, 2)


def feature_world(
    features: list[MapFeature],
    roads: list[Road],
    widths: np.ndarray,
    drivable: shapely.Geometry,
    built: shapely.Geometry,
    cfg: WorldConfig,
    rng: np.random.Generator,
) -> tuple[list[MapFeature], Props, dict[str, shapely.Geometry], list[shapely.Geometry]]:
    """The features the world keeps, their meshes, the ground they paint and their footprints on the
    ground (trunks, poles, barriers: what a parked car must leave free)."""
    features = [f for f in features if f.geometry is not None and not f.geometry.is_empty]
    standing = [i for i, f in enumerate(features) if f.cls in ("tree", "pole")]
    moved = _off_carriageway([features[i] for i in standing], drivable, built, cfg.kerb_clearance)
    kept_at = dict(zip(standing, moved, strict=True))
    features = [kept_at.get(i, f) for i, f in enumerate(features)]
    features = [f for f in features if f is not None]
    by: dict[str, list[MapFeature]] = {}
    for f in features:
        by.setdefault(f.cls, []).append(f)
    trees, poles = by.get("tree", []), by.get("pole", [])
    mb = _MeshBuilder()
    foot: list[shapely.Geometry] = []

    # Trees: a trunk and a low-poly crown, each a little irregular.
    xy = _points(trees)
    n = len(xy)
    if n:
        trunk_h = rng.uniform(*cfg.tree_trunk_height, n)
        r = rng.uniform(*cfg.tree_crown_radius, n)
        vs = rng.uniform(0.9, 1.3, n)
        cyl, sph = _cylinder(), _sphere()
        trunk = np.c_[np.full((n, 2), TRUNK_RADIUS), trunk_h + 0.3 * r]
        mb.add(cyl, _place(cyl[0], trunk, np.zeros(n), np.c_[xy, np.zeros(n)]), "tree", _TRUNK)
        bumpy = sph[0][None] * (1.0 + 0.12 * rng.uniform(-1, 1, (n, len(sph[0]), 1)))
        centre = np.c_[xy, trunk_h + 0.95 * r * vs]
        crown = _place(bumpy, np.c_[r, r, r * vs], rng.uniform(0, 2 * np.pi, n), centre)
        mb.add(sph, crown, "tree", np.asarray(_CROWN) * rng.uniform(0.75, 1.3, (n, 3)))
        foot.extend(shapely.buffer(shapely.points(xy), TRUNK_RADIUS + 0.3).tolist())

    # Poles: street lamps with a head over the road, traffic lights with a signal head, other poles bare.
    xy = _points(poles)
    if len(xy):
        kind = np.array(
            [{"street_lamp": 0, "traffic_signals": 1}.get(f.tags.get("highway", ""), 2) for f in poles]
        )
        h = np.select(
            [kind == 0, kind == 1],
            [rng.uniform(*cfg.lamp_height, len(xy)), rng.uniform(*SIGNAL_HEIGHT, len(xy))],
            rng.uniform(*UTILITY_POLE_HEIGHT, len(xy)),
        )
        cyl, box = _cylinder(), _box()
        n = len(xy)
        shaft = np.c_[np.full((n, 2), POLE_RADIUS), h]
        mb.add(cyl, _place(cyl[0], shaft, np.zeros(n), np.c_[xy, np.zeros(n)]), "pole", _POLE)
        # Heads face the nearest carriageway.
        q = shapely.get_coordinates(shapely.shortest_line(shapely.points(xy), drivable))[1::2]
        d = q - xy
        yaw = np.arctan2(d[:, 1], d[:, 0])
        ahead = np.c_[np.cos(yaw), np.sin(yaw)]
        for k, size, off, albedo, glow in (
            (0, LAMP_HEAD, LAMP_HEAD[0] / 2, _LAMP_HEAD, True),
            (1, SIGNAL_HEAD, POLE_RADIUS + SIGNAL_HEAD[1] / 2, _SIGNAL_HEAD, False),
        ):
            m = kind == k
            if not m.any():
                continue
            at = np.c_[xy[m] + ahead[m] * off, h[m] - size[2]]
            mb.add(box, _place(box[0], np.tile(size, (m.sum(), 1)), yaw[m], at), "pole", albedo, glow)
        foot.extend(shapely.buffer(shapely.points(xy), POLE_RADIUS + 0.3).tolist())

    # Barriers: thin walls along their ways, stopping short of the carriageway.
    keep_clear = drivable.buffer(0.3)
    shapely.prepare(keep_clear)
    box = _box()
    for f in by.get("barrier", []):
        kind = f.tags.get("barrier", "fence")
        height, thick = BARRIER_SIZE.get(kind, BARRIER_SIZE["fence"])
        height = _float_tag(f.tags, "height") or height
        line = shapely.difference(f.geometry, keep_clear) if keep_clear.intersects(f.geometry) else f.geometry
        if line.is_empty:
            continue
        segs = []
        for part in getattr(line, "geoms", [line]):
            if part.geom_type != "LineString":
                continue
            c = np.asarray(part.coords)[:, :2]
            segs.append(np.stack([c[:-1], c[1:]], 1))
        if not segs:
            continue
        s = np.concatenate(segs)
        d = s[:, 1] - s[:, 0]
        ln = np.hypot(d[:, 0], d[:, 1])
        s, d, ln = s[ln > 1e-3], d[ln > 1e-3], ln[ln > 1e-3]
        if not len(s):
            continue
        m = len(s)
        verts = _place(
            box[0],
            np.c_[ln + thick, np.full(m, thick), np.full(m, height)],
            np.arctan2(d[:, 1], d[:, 0]),
            np.c_[s.mean(1), np.zeros(m)],
        )
        albedo = np.asarray(_BARRIER_ALBEDO.get(kind, _BARRIER_ALBEDO["fence"])) * rng.uniform(0.85, 1.15)
        mb.add(box, verts, "barrier", albedo)
        foot.append(line.buffer(thick / 2 + 0.3))

    # Ground: grass, surface parking lots with their bays, footways, zebra crossings.
    def areas(fs: list[MapFeature]) -> shapely.Geometry:
        polys = [f.geometry for f in fs if f.geometry.geom_type in ("Polygon", "MultiPolygon")]
        return shapely.union_all(polys) if polys else shapely.Polygon()

    def union(gs: list[shapely.Geometry]) -> shapely.Geometry:
        return shapely.union_all(gs) if gs else shapely.Polygon()

    surface = [f for f in by.get("parking", []) if f.tags.get("parking", "surface") in ("surface", "lane")]
    paths = [f for f in by.get("footway", []) if f.geometry.geom_type in ("LineString", "MultiLineString")]
    ground = {
        "grass": areas(by.get("green", [])),
        "parking": areas(surface),
        "parking_bays": union([parking_bays(f.geometry) for f in surface]),
        "footway": union(
            [
                shapely.MultiLineString(lines).buffer(width / 2, cap_style="flat")
                for width, lines in _by_width(paths).items()
            ]
        ),
        "crossing": _stripes(by.get("crossing", []), roads, widths, drivable),
    }
    return features, mb.build(), ground, foot
