"""Fixtures of the OSM tests: the Helsinki extract read (and indexed) once per session."""

from __future__ import annotations

import pytest
from osm_fixtures import HELSINKI, HELSINKI_ORIGIN

from holo.osm import read_osm


@pytest.fixture(scope="session")
def helsinki():
    return read_osm(HELSINKI, HELSINKI_ORIGIN, progress=False)
