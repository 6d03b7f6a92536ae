"""The OSM classes holo reads and rasterizes: plain names, importable without the readers.

``road`` and ``building`` are the paper's map (HOLO's input). The further classes follow the kinds of
OrienterNet's map (Sarlin et al., CVPR 2023: areas, ways and nodes, docs/osm.md) and keep those a car's
cameras see at street level: what places a car along a street whose roads and buildings repeat.
"""

from __future__ import annotations

from dataclasses import dataclass

#: The paper's map classes, in their channel order (roads, buildings): ``map.classes``' default.
CLASSES: tuple[str, ...] = ("road", "building")

#: Drivable ``highway`` classes kept by HOLO (authors' list, with the missing comma of their
#: ``'tertiary_link' 'living_street'`` fixed).
DEFAULT_ROAD_CLASSES: tuple[str, ...] = (
    "trunk",
    "trunk_link",
    "primary",
    "primary_link",
    "secondary",
    "secondary_link",
    "tertiary",
    "tertiary_link",
    "unclassified",
    "residential",
    "living_street",
    "road",
)


@dataclass(frozen=True)
class FeatureClass:
    """A map class beyond roads and buildings: which OSM elements it holds and how it is drawn.

    ``geometry``: ``point`` (tagged nodes), ``line`` (open or closed tagged ways) or ``area`` (closed
    tagged ways and multipolygon relations). ``tags``: (key, values) pairs, an element belongs to the
    class when any pair matches. ``size_m``: a point's disc diameter, a line's width where it is drawn
    wider than one pixel (segmentation targets, BEV targets).
    """

    name: str
    geometry: str
    tags: tuple[tuple[str, tuple[str, ...]], ...]
    size_m: float

    def matches(self, tags) -> bool:
        """Whether OSM tags (a mapping) put an element of the right geometry in this class."""
        return any(tags.get(key) in values for key, values in self.tags)


#: The classes beyond roads and buildings, by name, in their default channel order.
FEATURE_CLASSES: dict[str, FeatureClass] = {
    c.name: c
    for c in (
        FeatureClass(
            "footway",
            "line",
            (("highway", ("footway", "path", "pedestrian", "cycleway", "steps", "bridleway")),),
            2.0,
        ),
        FeatureClass("crossing", "point", (("highway", ("crossing",)), ("railway", ("crossing",))), 4.0),
        FeatureClass("parking", "area", (("amenity", ("parking",)), ("parking", ("surface",))), 0.0),
        FeatureClass(
            "green",
            "area",
            (
                ("landuse", ("grass", "meadow", "village_green", "recreation_ground", "forest", "cemetery")),
                ("leisure", ("park", "garden", "pitch", "playground", "dog_park")),
                ("natural", ("wood", "scrub", "grassland", "heath")),
            ),
            0.0,
        ),
        FeatureClass(
            "barrier",
            "line",
            (("barrier", ("fence", "wall", "hedge", "retaining_wall", "guard_rail", "kerb", "city_wall")),),
            0.6,
        ),
        FeatureClass("tree", "point", (("natural", ("tree",)),), 3.0),
        FeatureClass(
            "pole",
            "point",
            (
                ("highway", ("street_lamp", "traffic_signals")),
                ("power", ("pole",)),
                ("man_made", ("utility_pole", "flagpole")),
            ),
            1.0,
        ),
    )
}

#: Every class a tile can hold.
ALL_CLASSES: tuple[str, ...] = (*CLASSES, *FEATURE_CLASSES)


def class_geometry(name: str) -> str:
    """``line`` for roads, ``area`` for buildings, else the feature class's geometry."""
    return {"road": "line", "building": "area"}.get(name) or FEATURE_CLASSES[name].geometry
