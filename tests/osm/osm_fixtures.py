"""Shared data of the OSM tests: the committed Helsinki extract (ODbL, see tests/data/README.md)."""

from __future__ import annotations

from pathlib import Path

HELSINKI = Path(__file__).resolve().parents[1] / "data" / "helsinki.osm.pbf"
#: Centre of the extract; the frame of every Helsinki test.
HELSINKI_ORIGIN = (60.1716, 24.9443)


def write_xml(path: Path, body: str) -> Path:
    """A minimal .osm XML file around ``body``."""
    path.write_text(
        f"<?xml version='1.0' encoding='UTF-8'?>\n<osm version='0.6' generator='test'>\n{body}\n</osm>\n"
    )
    return path
