import math
import pickle
import warnings

import cv2
import numpy as np
import osmium
import pymap3d
import pytest
import shapely
import torch
from osm_fixtures import HELSINKI, HELSINKI_ORIGIN

from holo.errors import InputError
from holo.geometry import SE2, GridSpec
from holo.osm import CityRaster, OSMMap, OSMStats, OutsideMapWarning, rasterize_tile, resolve_origin
from holo.osm.types import Building, Road

ATENEUM = 8033120  # closed way, the Ateneum art museum
UNIVERSITY = 1320784  # multipolygon relation with a courtyard, University of Helsinki main building
MAP_GRID = GridSpec(256, 256, 0.5)


def iou(a: np.ndarray, b: np.ndarray) -> float:
    a, b = a.astype(bool), b.astype(bool)
    return (a & b).sum() / max((a | b).sum(), 1)


def pixel_centres_world(x: float, y: float, yaw: float, grid: GridSpec) -> np.ndarray:
    """[H, W, 2] world coordinates of every pixel centre, through holo.geometry (GridSpec, SE2)."""
    fl = grid.pixel_to_metric(grid.pixel_centers(torch.float64))
    return (
        SE2(torch.tensor([x, y, yaw], dtype=torch.float64))
        .apply(fl.reshape(-1, 2))
        .reshape(*fl.shape)
        .numpy()
    )


def centre_mask(geom, x, y, yaw, grid) -> np.ndarray:
    w = pixel_centres_world(x, y, yaw, grid)
    return shapely.contains_xy(geom, w[..., 0], w[..., 1])


def by_id(osm: OSMMap, osm_id: int) -> Building:
    return next(b for b in osm.buildings if b.osm_id == osm_id)


def random_poses(osm: OSMMap, n: int, seed: int) -> np.ndarray:
    rng = np.random.default_rng(seed)
    xmin, ymin, xmax, ymax = osm.bounds
    return np.stack(
        [
            rng.uniform(xmin + 64, xmax - 64, n),
            rng.uniform(ymin + 64, ymax - 64, n),
            rng.uniform(-np.pi, np.pi, n),
        ],
        1,
    )


@pytest.fixture(scope="module")
def cache_5m(helsinki):
    return CityRaster.build(helsinki, 0.5, road_width_m=5.0)


@pytest.fixture(scope="module")
def cache_1px(helsinki):
    return CityRaster.build(helsinki, 0.5, road_width_m=None)


def synthetic_map() -> OSMMap:
    """A 10 m square building centred 20 m east of the origin, a 59 m north-south road 10.5 m west of it."""
    square = shapely.box(15.0, -5.0, 25.0, 5.0)
    road = Road(osm_id=1, highway="residential", coords=np.array([[-10.5, -29.5], [-10.5, 29.5]]))
    return OSMMap(
        [road], [Building(osm_id=2, polygon=square)], OSMStats(), resolve_origin("0,0"), (-10, -30, 25, 30)
    )


def test_tile_follows_the_heading_up_convention():
    osm, grid = synthetic_map(), GridSpec(64, 64, 1.0)
    north_up = rasterize_tile(osm, 0.0, 0.0, math.pi / 2, grid)
    expected = np.zeros((64, 64), np.uint8)
    expected[32 - 5 : 32 + 5, 32 + 15 : 32 + 25] = 1  # east is to the right
    np.testing.assert_array_equal(north_up[1], expected)
    # A 1 px line through the pixel centres of column 21 (10.5 m west), rows 2..61.
    assert north_up[0][2:62, 21].all() and north_up[0].sum() == 60
    heading_east = rasterize_tile(osm, 0.0, 0.0, 0.0, grid)
    expected = np.zeros((64, 64), np.uint8)
    expected[32 - 25 : 32 - 15, 32 - 5 : 32 + 5] = 1  # ahead is up
    np.testing.assert_array_equal(heading_east[1], expected)
    assert heading_east[0][42, 2:62].all() and heading_east[0].sum() == 60  # behind: 10.5 m below the centre
    wide = rasterize_tile(osm, 0.0, 0.0, math.pi / 2, grid, road_width_m=5.0, classes=["road"])
    assert wide.shape == (1, 64, 64) and wide[0, 32, 18:25].tolist() == [
        0,
        1,
        1,
        1,
        1,
        1,
        0,
    ]  # x in [-13, -8]


def test_a_90_degree_yaw_turn_rotates_the_tile_clockwise(helsinki):
    x, y, yaw = 37.0, -212.0, 0.4
    a = rasterize_tile(helsinki, x, y, yaw, MAP_GRID, road_width_m=5.0)
    b = rasterize_tile(helsinki, x, y, yaw + math.pi / 2, MAP_GRID, road_width_m=5.0)
    assert a.sum() > 10_000
    # Turning left (counter-clockwise) by 90 deg turns the world clockwise in a heading-up tile.
    mismatch = (b != np.rot90(a, -1, axes=(1, 2))).sum(axis=(1, 2))
    assert (mismatch <= 1e-3 * a.sum(axis=(1, 2))).all()


def test_a_real_building_is_filled_at_the_pixels_of_its_enu_polygon(helsinki):
    class Nodes(osmium.SimpleHandler):
        def __init__(self):
            super().__init__()
            self.lonlat = None

        def way(self, w):
            if w.id == ATENEUM:
                self.lonlat = np.array([(n.lon, n.lat) for n in w.nodes])

    nodes = Nodes()
    nodes.apply_file(str(HELSINKI), locations=True)
    e, n, _ = pymap3d.geodetic2enu(nodes.lonlat[:, 1], nodes.lonlat[:, 0], 0.0, *HELSINKI_ORIGIN, 0.0)
    polygon = shapely.Polygon(np.stack([e, n], -1))  # independent of holo's projection
    assert polygon.area == pytest.approx(by_id(helsinki, ATENEUM).polygon.area, rel=1e-6)
    x, y = polygon.centroid.x + 7.3, polygon.centroid.y - 4.1
    yaw = math.radians(-37.0)
    grid = MAP_GRID
    tile = rasterize_tile(helsinki, x, y, yaw, grid, classes=("building",))[0].astype(bool)
    expected = centre_mask(polygon, x, y, yaw, grid)
    assert expected.sum() == pytest.approx(polygon.area / 0.25, rel=0.02)
    _, near = helsinki.index.query(x, y, yaw, grid)
    elsewhere = np.zeros_like(expected)
    for i in near:
        if helsinki.buildings[i].osm_id != ATENEUM:
            elsewhere |= centre_mask(helsinki.buildings[i].polygon, x, y, yaw, grid)
    assert (tile[expected]).all()
    assert (tile[~expected & ~elsewhere]).sum() <= 2  # centres within micrometres of an edge may differ


def test_multipolygon_holes_stay_empty(helsinki, cache_5m):
    polygon = by_id(helsinki, UNIVERSITY).polygon
    hole = shapely.Polygon(polygon.interiors[0])
    x, y, yaw = hole.centroid.x, hole.centroid.y, 1.1
    grid = GridSpec(128, 128, 0.5)
    inside_hole = centre_mask(hole.buffer(-0.5), x, y, yaw, grid)
    in_ring = centre_mask(polygon.buffer(-0.5), x, y, yaw, grid)
    assert inside_hole.sum() > 1000 and in_ring.sum() > 5000
    for tile in (rasterize_tile(helsinki, x, y, yaw, grid)[1], cache_5m.tile(x, y, yaw, grid)[1]):
        assert not tile[inside_hole].any()
        assert tile[in_ring].all()


def test_cache_agrees_with_direct_rasterization(helsinki, cache_5m):
    inter, union = np.zeros(2), np.zeros(2)
    for x, y, yaw in random_poses(helsinki, 12, seed=0):
        direct = rasterize_tile(helsinki, x, y, yaw, MAP_GRID, road_width_m=5.0).astype(bool)
        cached = cache_5m.tile(x, y, yaw, MAP_GRID).astype(bool)
        inter += (direct & cached).sum(axis=(1, 2))
        union += (direct | cached).sum(axis=(1, 2))
        for c in range(2):
            if direct[c].sum() > 2000:
                assert iou(direct[c], cached[c]) >= 0.97
    assert (inter / union >= 0.98).all(), inter / union


def road_pieces(channel: np.ndarray) -> int:
    """8-connected pieces of a road channel: a broken line shows up as extra pieces."""
    return cv2.connectedComponents(channel, connectivity=8)[0] - 1


@pytest.mark.parametrize("grid", [MAP_GRID, GridSpec(96, 64, 1.0)])
def test_one_pixel_road_cache_matches_direct_lines(helsinki, cache_1px, grid):
    poses = random_poses(helsinki, 10, seed=1)
    poses[:5, 2] = [0.0, math.pi / 4, 0.3, -1.9, 2.8]  # axis-aligned, diagonal and arbitrary headings
    inter, union = np.zeros(2), np.zeros(2)
    for x, y, yaw in poses:
        direct = rasterize_tile(helsinki, x, y, yaw, grid)
        cached = cache_1px.tile(x, y, yaw, grid)
        inter += (direct & cached).sum(axis=(1, 2))
        union += (direct | cached).sum(axis=(1, 2))
        if direct[0].sum() > 100:
            assert iou(direct[0], cached[0]) >= 0.95, (x, y, yaw)
        # One piece of slack for a line grazing the tile border; a 1 px band warped from a raster
        # broke a tile's lines into up to ~70 pieces where direct drawing has at most 5.
        assert abs(road_pieces(cached[0]) - road_pieces(direct[0])) <= 1, (x, y, yaw)
    assert inter[0] / union[0] >= 0.95 and inter[1] / union[1] >= 0.98, inter / union


def test_one_pixel_road_cache_survives_save_load_and_pickle(helsinki, cache_1px, tmp_path):
    pose = (10.0, 20.0, 2.0)
    roads_only = CityRaster.build(helsinki, 0.5, classes=("road",))
    assert roads_only.data.shape[2] == 0  # nothing left to rasterize: the lines are vectors
    assert cache_1px.tile(*pose, MAP_GRID)[0].sum() > 200
    np.testing.assert_array_equal(roads_only.tile(*pose, MAP_GRID)[0], cache_1px.tile(*pose, MAP_GRID)[0])
    for cache in (cache_1px, roads_only):
        cache.save(tmp_path / "c.npz")
        for copy in (CityRaster.load(tmp_path / "c.npz"), pickle.loads(pickle.dumps(cache))):
            assert len(copy.lines["road"]) == len(helsinki.roads)
            np.testing.assert_array_equal(copy.tile(*pose, MAP_GRID), cache.tile(*pose, MAP_GRID))


def test_batched_tiles_equal_single_tiles(helsinki, cache_5m):
    poses = random_poses(helsinki, 5, seed=2)
    batch = cache_5m.tiles(poses, MAP_GRID)
    assert batch.shape == (5, 2, 256, 256) and batch.dtype == np.uint8 and set(np.unique(batch)) <= {0, 1}
    for tile, pose in zip(batch, poses, strict=True):
        single = cache_5m.tile(*pose, MAP_GRID)
        assert single.flags.c_contiguous and single.dtype == np.uint8
        np.testing.assert_array_equal(tile, single)


def test_tile_outside_the_extract_warns_and_is_empty(helsinki, cache_5m):
    x, y = helsinki.bounds[2] + 500.0, 0.0
    with pytest.warns(OutsideMapWarning, match="outside"):
        direct = rasterize_tile(helsinki, x, y, 0.3, MAP_GRID)
    with pytest.warns(OutsideMapWarning, match="outside"):
        cached = cache_5m.tile(x, y, 0.3, MAP_GRID)
    assert direct.shape == cached.shape == (2, 256, 256) and not direct.any() and not cached.any()
    with warnings.catch_warnings():  # a tile straddling the edge is not "outside"
        warnings.simplefilter("error")
        assert cache_5m.tile(helsinki.bounds[2], 0.0, 0.3, MAP_GRID).any()


def test_cache_save_load_roundtrip(helsinki, cache_5m, tmp_path):
    path = tmp_path / "sub" / "helsinki.npz"
    cache_5m.save(path)
    assert [p.name for p in path.parent.iterdir()] == ["helsinki.npz"]  # no temporary left behind
    loaded = CityRaster.load(path)
    np.testing.assert_array_equal(loaded.data, cache_5m.data)
    assert (loaded.classes, loaded.road_width_m, loaded.bounds) == (cache_5m.classes, 5.0, cache_5m.bounds)
    assert loaded.alignment["lat0"] == HELSINKI_ORIGIN[0]
    pose = (10.0, 20.0, 2.0)
    np.testing.assert_array_equal(loaded.tile(*pose, MAP_GRID), cache_5m.tile(*pose, MAP_GRID))


def test_cache_load_errors(tmp_path):
    with pytest.raises(InputError, match="no such map cache"):
        CityRaster.load(tmp_path / "none.npz")
    bad = tmp_path / "bad.npz"
    bad.write_bytes(b"not a zip")
    with pytest.raises(InputError, match="not a holo map cache"):
        CityRaster.load(bad)
    np.savez(tmp_path / "other.npz", x=np.zeros(3))
    with pytest.raises(InputError, match="not a holo map cache"):
        CityRaster.load(tmp_path / "other.npz")
    meta = '{"version": 1, "shape": [1, 1, 1], "mpp": 1, "x0": 0, "y_top": 0, "classes": [], "road_width_m": null, '
    np.savez(tmp_path / "old.npz", data=np.zeros((1, 1, 1), np.uint8), meta=np.array(meta + '"tile_mpp": 1}'))
    with pytest.raises(InputError, match="version 1 is not"):
        CityRaster.load(tmp_path / "old.npz")


def test_bad_arguments(helsinki):
    with pytest.raises(InputError, match="unknown map classes"):
        rasterize_tile(helsinki, 0, 0, 0, MAP_GRID, classes=("water",))
    with pytest.raises(InputError, match="road width"):
        rasterize_tile(helsinki, 0, 0, 0, MAP_GRID, road_width_m=-1.0)
    with pytest.raises(InputError, match="no roads or buildings"):
        CityRaster.build(OSMMap([], [], OSMStats(), resolve_origin("0,0"), None), 0.5)


@pytest.mark.parametrize("grid", [GridSpec(128, 256, 0.5), GridSpec(96, 64, 1.0)])
def test_cache_serves_non_square_and_coarser_grids(helsinki, cache_5m, grid):
    inter, union = np.zeros(2), np.zeros(2)
    for x, y, yaw in random_poses(helsinki, 4, seed=3):
        direct = rasterize_tile(helsinki, x, y, yaw, grid, road_width_m=5.0).astype(bool)
        cached = cache_5m.tile(x, y, yaw, grid).astype(bool)
        assert cached.shape == (2, grid.height, grid.width)
        inter += (direct & cached).sum(axis=(1, 2))
        union += (direct | cached).sum(axis=(1, 2))
    assert (inter / union >= 0.98).all(), inter / union


def test_a_cache_write_that_fails_leaves_no_stray_traceback(monkeypatch):
    """A full disk mid-write: the error propagates once, and the zip archive is closed with it (numpy's
    savez leaves it to the garbage collector, which then printed a traceback about a closed file)."""
    import errno
    import gc
    import io
    import sys

    from holo.osm.raster import _write_npz

    class FullDisk(io.BytesIO):
        def write(self, b):
            if self.tell() + len(b) > 2000:
                raise OSError(errno.ENOSPC, "No space left on device")
            return super().write(b)

    stray = []
    monkeypatch.setattr(sys, "unraisablehook", stray.append)
    # As in atomic_write: the file is closed while the error propagates (numpy's savez fails this).
    with pytest.raises(OSError, match="No space left"), FullDisk() as f:
        _write_npz(f, {"data": np.arange(10_000), "meta": np.array("{}")})
    gc.collect()
    assert stray == []
    ok = io.BytesIO()
    _write_npz(ok, {"data": np.arange(5), "meta": np.array("{}")})
    ok.seek(0)
    with np.load(ok) as z:  # what it writes is an .npz that numpy reads
        assert z["data"].tolist() == [0, 1, 2, 3, 4] and str(z["meta"]) == "{}"
