"""OpenStreetMap: reading, alignment to the dataset frame, spatial index and rasterization (docs/osm.md).

The names below are imported from their modules on first use, so that ``holo.osm.classes`` (what the
command line's help needs) loads without the readers, shapely or OpenCV.
"""

from holo.lazy import lazy_exports

_WHERE = {
    "KNOWN_ORIGINS": "holo.osm.align",
    "Alignment": "holo.osm.align",
    "resolve_origin": "holo.osm.align",
    "MapIndex": "holo.osm.index",
    "tile_footprint": "holo.osm.index",
    "CLASSES": "holo.osm.classes",
    "DEFAULT_ROAD_CLASSES": "holo.osm.classes",
    "CityRaster": "holo.osm.raster",
    "OutsideMapWarning": "holo.osm.raster",
    "rasterize_tile": "holo.osm.raster",
    "world_to_tile_px": "holo.osm.raster",
    "OSMMap": "holo.osm.reader",
    "OSMStats": "holo.osm.reader",
    "read_osm": "holo.osm.reader",
    "Building": "holo.osm.types",
    "Road": "holo.osm.types",
}

__all__ = sorted(_WHERE)


__getattr__ = lazy_exports(__name__, _WHERE)
