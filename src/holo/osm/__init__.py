"""OpenStreetMap: reading, alignment to the dataset frame, spatial index and rasterization (docs/osm.md).

The names below are imported from their modules on first use, so that ``holo.osm.classes`` (what the
command line's help needs) loads without the readers, shapely or OpenCV.
"""

from importlib import import_module

_WHERE = {
    "KNOWN_ORIGINS": "align",
    "Alignment": "align",
    "resolve_origin": "align",
    "MapIndex": "index",
    "tile_footprint": "index",
    "CLASSES": "classes",
    "DEFAULT_ROAD_CLASSES": "classes",
    "CityRaster": "raster",
    "OutsideMapWarning": "raster",
    "rasterize_tile": "raster",
    "world_to_tile_px": "raster",
    "OSMMap": "reader",
    "OSMStats": "reader",
    "read_osm": "reader",
    "Building": "types",
    "Road": "types",
}

__all__ = sorted(_WHERE)


def __getattr__(name: str):
    if name in _WHERE:
        return getattr(import_module(f"holo.osm.{_WHERE[name]}"), name)
    raise AttributeError(f"module 'holo.osm' has no attribute {name!r}")
