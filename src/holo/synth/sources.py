"""Where a world comes from: a real OSM extract or the procedural generator."""

from __future__ import annotations

from dataclasses import asdict, dataclass
from pathlib import Path

from holo.geometry import LocalENU
from holo.osm import read_osm, resolve_origin
from holo.synth.procedural import ProceduralConfig, procedural_city
from holo.synth.world import World, WorldConfig, build_world

#: Origin (lat, lon) of procedural worlds: arbitrary, recorded like any other origin.
PROCEDURAL_ORIGIN = (60.1699, 24.9384)
#: Distance (m) between the origin and the south-west corner of an OSM extract's data.
ORIGIN_MARGIN_M = 60.0


@dataclass
class Source:
    """A true world with the WGS84 origin of its ENU frame and a location name."""

    world: World
    origin: tuple[float, float]
    location: str
    info: dict


def from_osm(path: str | Path, seed: int, cfg: WorldConfig | None = None) -> Source:
    """World from an OSM extract, in the ENU frame about a point just south-west of its data.

    The origin sits south-west of the data so that all map coordinates are non-negative, as nuScenes
    map frames and basemaps assume.
    """
    path = Path(path)
    first = read_osm(path, progress=False)
    x0, y0 = (
        (first.bounds[0] - ORIGIN_MARGIN_M, first.bounds[1] - ORIGIN_MARGIN_M) if first.bounds else (0.0, 0.0)
    )
    lat, lon = LocalENU(first.alignment.lat0, first.alignment.lon0).to_geodetic(x0, y0, 0.0)[:2].tolist()
    osm = read_osm(path, resolve_origin(f"{lat!r},{lon!r}"), progress=False)
    # Map features where the reader classifies them (OSMMap.features).
    world = build_world(osm.roads, osm.buildings, seed, cfg, osm.features)
    name = path.name.split(".")[0]
    info = {
        "source": "osm",
        "file": path.name,
        "roads": len(world.roads),
        "buildings": len(world.buildings),
        "features": len(world.features),
        "attribution": "(c) OpenStreetMap contributors, ODbL",
    }
    return Source(world, (lat, lon), name, info)


def procedural(
    seed: int,
    cfg: ProceduralConfig | None = None,
    world_cfg: WorldConfig | None = None,
    name: str | None = None,
) -> Source:
    """A procedural city (jittered grid of streets, building lots and map features); ``name``: its preset's."""
    cfg = cfg or ProceduralConfig()
    roads, buildings, features = procedural_city(seed, cfg)
    world = build_world(roads, buildings, seed, world_cfg, features)
    info = {
        "source": "procedural",
        "preset": name,
        "config": asdict(cfg),
        "roads": len(world.roads),
        "buildings": len(world.buildings),
        "features": len(world.features),
    }
    location = f"procedural-{seed}" if name in (None, "dense") else f"procedural-{name}-{seed}"
    return Source(world, PROCEDURAL_ORIGIN, location, info)
