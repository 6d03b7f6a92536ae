"""OpenStreetMap: reading, alignment to the dataset frame, spatial index and rasterization (docs/osm.md)."""

from holo.osm.align import KNOWN_ORIGINS, Alignment, resolve_origin
from holo.osm.index import MapIndex, tile_footprint
from holo.osm.raster import CLASSES, CityRaster, OutsideMapWarning, rasterize_tile, world_to_tile_px
from holo.osm.reader import DEFAULT_ROAD_CLASSES, OSMMap, OSMStats, read_osm
from holo.osm.types import Building, Road

__all__ = [
    "CLASSES",
    "DEFAULT_ROAD_CLASSES",
    "KNOWN_ORIGINS",
    "Alignment",
    "Building",
    "CityRaster",
    "MapIndex",
    "OSMMap",
    "OSMStats",
    "OutsideMapWarning",
    "Road",
    "rasterize_tile",
    "read_osm",
    "resolve_origin",
    "tile_footprint",
    "world_to_tile_px",
]
