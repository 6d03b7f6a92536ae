import math

import numpy as np
import pytest
import shapely

from holo.geometry import GridSpec
from holo.osm import MapIndex, tile_footprint


def test_footprint_corners_follow_the_pose():
    fp = tile_footprint(10.0, 20.0, math.pi / 2, GridSpec(40, 20, 1.0))  # 40 m forward (north) x 20 m wide
    np.testing.assert_allclose(fp.bounds, (0.0, 0.0, 20.0, 40.0), atol=1e-9)
    rotated = tile_footprint(0.0, 0.0, 0.3, GridSpec(40, 20, 1.0), margin_m=2.0)
    assert rotated.area == pytest.approx(44 * 24)


def test_query_returns_exactly_the_intersecting_elements(helsinki):
    index = MapIndex(helsinki)
    grid = GridSpec(256, 256, 0.5)
    for x, y, yaw in [(0.0, 0.0, 0.2), (-300.0, 500.0, 2.5), (400.0, -700.0, -1.0)]:
        roads, buildings = index.query(x, y, yaw, grid, margin_m=1.0)
        fp = tile_footprint(x, y, yaw, grid, 1.0)
        np.testing.assert_array_equal(roads, np.flatnonzero(shapely.intersects(index.road_lines, fp)))
        np.testing.assert_array_equal(
            buildings, np.flatnonzero(shapely.intersects(index.building_polygons, fp))
        )
        assert 0 < len(buildings) < len(helsinki.buildings) / 4


def test_map_index_is_cached_on_the_map(helsinki):
    assert helsinki.index is helsinki.index and helsinki.index.map is helsinki
