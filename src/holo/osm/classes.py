"""The OSM classes holo reads and rasterizes: plain names, importable without the readers."""

#: Classes a tile can hold, in their default channel order (the map input of HOLO: roads, buildings).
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
