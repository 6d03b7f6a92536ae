"""The SD map of a synthetic dataset: the true world perturbed by an OSM-like error model, as an OSM file.

Real OSM is not the truth: a whole city is shifted by a roughly constant drift (nuScenes needed
hand-tuned corrections of ~1e-4 deg, facts.md), nodes are off by a metre or so, and some roads and
buildings are missing. ``ErrorModel`` reproduces these three errors; the realised values are recorded in
the dataset's meta.json. Map features (trees, poles, crossings as tagged nodes; footways and barriers
as ways; parking lots and green areas as closed ways or multipolygons) drift and jitter with the rest;
the SD map leaves out those the true world holds but OSM lacks (``MapFeature.mapped`` False) and drops
a further share at random. The file is written in WGS84 about the dataset origin with pyosmium, so the
dataset is aligned through holo's ordinary path ``read_osm(path, resolve_origin("LAT,LON"))``.
"""

from __future__ import annotations

import os
from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np
import osmium
import shapely

from holo.errors import InputError
from holo.geometry import LocalENU
from holo.osm.align import Alignment
from holo.synth.world import World


@dataclass(frozen=True)
class ErrorModel:
    """SD-map errors: constant drift (m), per-node Gaussian jitter (m, per axis), dropped fractions.

    ``drift_m`` None draws the drift from an isotropic Gaussian of ``drift_sigma_m`` per axis.
    ``drop_features``: share of the mapped features dropped at random; ``drop_unmapped``: leave out the
    features the world holds and OSM lacks (``MapFeature.mapped`` False).
    """

    drift_m: tuple[float, float] | None = None
    drift_sigma_m: float = 2.0
    jitter_m: float = 0.5
    drop_roads: float = 0.05
    drop_buildings: float = 0.1
    drop_features: float = 0.1
    drop_unmapped: bool = True

    def __post_init__(self) -> None:
        for name in ("drift_sigma_m", "jitter_m"):
            if not getattr(self, name) >= 0:
                raise InputError(f"error model: {name} must be >= 0, got {getattr(self, name)}")
        for name in ("drop_roads", "drop_buildings", "drop_features"):
            if not 0.0 <= getattr(self, name) < 1.0:
                raise InputError(f"error model: {name} must be in [0, 1), got {getattr(self, name)}")


#: No errors at all: the true world written in the SD map's format, every feature included.
TRUE_WORLD = ErrorModel(
    drift_m=(0.0, 0.0),
    drift_sigma_m=0.0,
    jitter_m=0.0,
    drop_roads=0.0,
    drop_buildings=0.0,
    drop_features=0.0,
    drop_unmapped=False,
)


def _node_key(xy: np.ndarray) -> list[tuple[float, float]]:
    return [(round(float(x), 3), round(float(y), 3)) for x, y in xy]


def _polygons(geom: shapely.Geometry) -> list[shapely.Polygon]:
    return [g for g in getattr(geom, "geoms", [geom]) if g.geom_type == "Polygon" and not g.is_empty]


def _rings(poly: shapely.Polygon) -> list[tuple[str, np.ndarray]]:
    """(role, open ring [N, 2]) of a polygon's outer and inner rings."""
    return [("outer", np.asarray(poly.exterior.coords)[:-1, :2])] + [
        ("inner", np.asarray(r.coords)[:-1, :2]) for r in poly.interiors
    ]


def _lines(geom: shapely.Geometry) -> list[np.ndarray]:
    return [
        np.asarray(g.coords)[:, :2] for g in getattr(geom, "geoms", [geom]) if g.geom_type == "LineString"
    ]


def _chain(ids: list[int]) -> list[int]:
    """Node ids with repeats of the previous one removed (vertices closer than the 1 mm node key)."""
    return [n for k, n in enumerate(ids) if k == 0 or n != ids[k - 1]]


def write_sdmap(
    world: World,
    origin: tuple[float, float] | Alignment,
    path: Path,
    model: ErrorModel,
    rng: np.random.Generator,
) -> dict:
    """Write the perturbed SD map of ``world`` to ``path`` (.osm XML) and return the realised error record.

    ``origin``: (lat, lon) of the world's ENU origin, or the ``Alignment`` a reader will apply (a real
    nuScenes map's, drift correction included), whose inverse places the nodes."""
    drift = np.array(model.drift_m if model.drift_m is not None else rng.normal(0.0, model.drift_sigma_m, 2))
    keep_r = rng.random(len(world.roads)) >= model.drop_roads
    keep_b = rng.random(len(world.buildings)) >= model.drop_buildings
    roads = [r for r, k in zip(world.roads, keep_r, strict=True) if k]
    buildings = [b for b, k in zip(world.buildings, keep_b, strict=True) if k]

    # One OSM node per distinct vertex, so junctions stay shared after jitter (as in real OSM).
    ring_lists: list[list[np.ndarray]] = [[r.coords[:, :2]] for r in roads]
    for b in buildings:
        for poly in getattr(b.polygon, "geoms", [b.polygon]):
            ring_lists.append([np.asarray(rg.coords)[:-1, :2] for rg in (poly.exterior, *poly.interiors)])
    keys: dict[tuple[float, float], int] = {}
    for rings in ring_lists:
        for ring in rings:
            for k in _node_key(ring):
                keys.setdefault(k, len(keys) + 1)
    xy = np.array(list(keys), dtype=np.float64).reshape(-1, 2)
    xy = xy + drift + rng.normal(0.0, model.jitter_m, xy.shape)

    # Features after everything else (their random draws leave the roads' and buildings' as they were):
    # points as tagged nodes of their own, the vertices of lines and areas shared with the roads' and
    # buildings' nodes where they coincide.
    listed = [f for f in world.features if f.mapped or not model.drop_unmapped]
    keep_f = rng.random(len(listed)) >= model.drop_features
    feats = [f for f, k in zip(listed, keep_f, strict=True) if k]
    points = [f for f in feats if f.geometry.geom_type == "Point"]
    shaped = [f for f in feats if f.geometry.geom_type != "Point"]
    fkeys: dict[tuple[float, float], int] = {}
    for f in shaped:
        parts = _lines(f.geometry) + [r for poly in _polygons(f.geometry) for _, r in _rings(poly)]
        for part in parts:
            for k in _node_key(part):
                if k not in keys:
                    fkeys.setdefault(k, len(keys) + len(fkeys) + 1)
    extra = np.concatenate(
        [
            np.array(list(fkeys), dtype=np.float64).reshape(-1, 2),
            np.array([f.geometry.coords[0][:2] for f in points], dtype=np.float64).reshape(-1, 2),
        ]
    )
    extra = extra + drift + rng.normal(0.0, model.jitter_m, extra.shape)
    node_of = {**keys, **fkeys}
    xy_all = np.concatenate([xy, extra])
    enu = None if isinstance(origin, Alignment) else LocalENU(*origin)

    def to_latlon(p: np.ndarray) -> np.ndarray:
        p = np.atleast_2d(p)
        if enu is None:
            return origin.unproject(p)[:, ::-1]
        return enu.to_geodetic(p[:, 0], p[:, 1], 0.0)[:, :2]

    latlon = to_latlon(xy_all)
    n_shared = len(keys) + len(fkeys)

    tmp = path.with_name(f".{path.stem}.tmp{path.suffix}")
    path.parent.mkdir(parents=True, exist_ok=True)
    if tmp.exists():
        tmp.unlink()
    with osmium.SimpleWriter(str(tmp)) as w:
        for nid, (lat, lon) in enumerate(latlon[:n_shared], start=1):
            w.add_node(osmium.osm.mutable.Node(id=nid, location=(float(lon), float(lat)), version=1))
        for nid, ((lat, lon), f) in enumerate(
            zip(latlon[n_shared:], points, strict=True), start=n_shared + 1
        ):
            w.add_node(
                osmium.osm.mutable.Node(
                    id=nid, location=(float(lon), float(lat)), tags=dict(f.tags), version=1
                )
            )
        way_id = 1
        for r in roads:
            tags = {"highway": r.highway, **{k: v for k, v in r.tags.items() if k in ("name", "ref")}}
            if r.lanes is not None:
                tags["lanes"] = str(r.lanes)
            if r.width is not None:
                tags["width"] = f"{r.width:g}"
            if r.oneway:
                tags["oneway"] = "yes"
            ids = [keys[k] for k in _node_key(r.coords[:, :2])]
            w.add_way(osmium.osm.mutable.Way(id=way_id, nodes=ids, tags=tags, version=1))
            way_id += 1
        relations = []

        def add_area(polys: list[shapely.Polygon], tags: dict[str, str]) -> None:
            """A closed way, or closed ways and a multipolygon relation for holes or several parts."""
            nonlocal way_id
            simple = len(polys) == 1 and not polys[0].interiors
            members = []
            for poly in polys:
                for role, ring in _rings(poly):
                    ids = _chain([node_of[k] for k in _node_key(ring)])
                    if ids[-1] == ids[0]:
                        ids = ids[:-1]
                    if len(ids) < 3:
                        continue
                    w.add_way(
                        osmium.osm.mutable.Way(
                            id=way_id, nodes=[*ids, ids[0]], tags=tags if simple else {}, version=1
                        )
                    )
                    members.append(("w", way_id, role))
                    way_id += 1
            if len(members) > 1 or (members and not simple):
                relations.append((members, {"type": "multipolygon", **tags}))

        for b in buildings:
            tags = {"building": b.tags.get("building", "yes"), "height": f"{b.height:.1f}"}
            add_area(list(getattr(b.polygon, "geoms", [b.polygon])), tags)
        for f in shaped:
            tags = dict(f.tags)
            if f.geometry.geom_type in ("Polygon", "MultiPolygon"):
                add_area(_polygons(f.geometry), tags)
                continue
            for line in _lines(f.geometry):
                ids = _chain([node_of[k] for k in _node_key(line)])
                if len(ids) >= 2:
                    w.add_way(osmium.osm.mutable.Way(id=way_id, nodes=ids, tags=tags, version=1))
                    way_id += 1
        for rid, (members, tags) in enumerate(relations, start=1):
            w.add_relation(osmium.osm.mutable.Relation(id=rid, members=members, tags=tags, version=1))
    os.replace(tmp, path)
    dlat, dlon = (to_latlon(drift)[0] - to_latlon(np.zeros(2))[0]).tolist()
    return {
        **asdict(model),
        "drift_m": drift.round(4).tolist(),
        "drift_deg": [dlat, dlon],
        "roads_dropped": int((~keep_r).sum()),
        "roads_total": len(world.roads),
        "buildings_dropped": int((~keep_b).sum()),
        "buildings_total": len(world.buildings),
        "features_unmapped": len(world.features) - len(listed),
        "features_dropped": int((~keep_f).sum()),
        "features_total": len(world.features),
        "sdmap_bounds_m": list(shapely.MultiPoint(xy_all).bounds) if len(xy_all) else None,
    }
