"""The feature classes read from a hand-made OSM file at known places and drawn where they are."""

from __future__ import annotations

import math

import numpy as np
import pytest
import shapely
from osm_fixtures import write_xml

from holo.errors import InputError
from holo.geometry import GridSpec, LocalENU
from holo.osm import CityRaster, rasterize_tile, read_osm
from holo.osm.classes import ALL_CLASSES, FEATURE_CLASSES

ORIGIN = (60.17, 24.94)
ENU = LocalENU(*ORIGIN)


class _Xml:
    """OSM XML of nodes placed in ENU metres about ``ORIGIN``."""

    def __init__(self) -> None:
        self.parts: list[str] = []
        self.next_id = 1

    @staticmethod
    def _tags(tags: dict[str, str]) -> str:
        return "".join(f"<tag k='{k}' v='{v}'/>" for k, v in tags.items())

    def node(self, e: float, n: float, **tags: str) -> int:
        lat, lon = ENU.to_geodetic(np.array(e), np.array(n))[:2].tolist()
        nid, self.next_id = self.next_id, self.next_id + 1
        self.parts.append(
            f"<node id='{nid}' lat='{lat!r}' lon='{lon!r}' version='1'>{self._tags(tags)}</node>"
        )
        return nid

    def way(self, points: list[tuple[float, float]], closed: bool = False, **tags: str) -> int:
        ids = [self.node(e, n) for e, n in points]
        ids += ids[:1] if closed else []
        wid, self.next_id = self.next_id, self.next_id + 1
        refs = "".join(f"<nd ref='{i}'/>" for i in ids)
        self.parts.append(f"<way id='{wid}' version='1'>{refs}{self._tags(tags)}</way>")
        return wid

    def relation(self, outer: int, inner: int, **tags: str) -> None:
        rid, self.next_id = self.next_id, self.next_id + 1
        members = (
            f"<member type='way' ref='{outer}' role='outer'/><member type='way' ref='{inner}' role='inner'/>"
        )
        self.parts.append(f"<relation id='{rid}' version='1'>{members}{self._tags(tags)}</relation>")


def _square(cx: float, cy: float, half: float) -> list[tuple[float, float]]:
    return [(cx - half, cy - half), (cx + half, cy - half), (cx + half, cy + half), (cx - half, cy + half)]


@pytest.fixture(scope="module")
def features_file(tmp_path_factory):
    x = _Xml()
    x.way([(-60.0, -35.0), (60.0, -35.0)], highway="residential")
    x.way([(-60.0, 45.0), (60.0, 45.0)], highway="residential")  # the map's extent holds every feature
    x.node(10.0, 0.0, natural="tree")
    x.node(-10.0, 5.0, highway="street_lamp")
    x.node(0.0, -10.0, highway="crossing")
    x.way([(-20.0, 20.0), (20.0, 20.0)], highway="footway", footway="sidewalk")
    x.way([(-20.0, -20.0), (20.0, -20.0)], barrier="fence")
    x.way(_square(30.0, 30.0, 5.0), closed=True, amenity="parking")
    outer = x.way(_square(-30.0, 30.0, 6.0), closed=True)
    inner = x.way(_square(-30.0, 30.0, 2.0), closed=True)
    x.relation(outer, inner, type="multipolygon", leisure="park")
    x.way([(-20.0, 10.0), (20.0, 10.0)], highway="footway", tunnel="yes")  # underground: skipped
    x.way([(40.0, -5.0), (50.0, -5.0), (50.0, 5.0)], amenity="parking")  # an open ring: dropped
    return write_xml(tmp_path_factory.mktemp("features") / "features.osm", "\n".join(x.parts))


def test_each_feature_class_is_read_with_its_geometry_at_its_place(features_file):
    m = read_osm(features_file, f"{ORIGIN[0]},{ORIGIN[1]}", progress=False)
    got = {f.cls: f.geometry for f in m.features}
    assert sorted(got) == sorted(FEATURE_CLASSES)
    assert m.stats.features_by_class == dict.fromkeys(FEATURE_CLASSES, 1)
    assert m.stats.skipped_features_underground == 1 and m.stats.dropped_features == 1
    for cls, (e, n) in {"tree": (10, 0), "pole": (-10, 5), "crossing": (0, -10)}.items():
        assert isinstance(got[cls], shapely.Point) and got[cls].distance(shapely.Point(e, n)) < 0.02
    assert got["footway"].hausdorff_distance(shapely.LineString([(-20, 20), (20, 20)])) < 0.02
    assert got["barrier"].hausdorff_distance(shapely.LineString([(-20, -20), (20, -20)])) < 0.02
    assert abs(got["parking"].area - 100.0) < 0.2
    assert abs(got["green"].area - (144.0 - 16.0)) < 0.2  # the hole kept
    assert len(m.roads) == 2 and not m.buildings
    assert m.bounds == pytest.approx((-60.0, -35.0, 60.0, 45.0), abs=0.02)


def test_feature_classes_are_chosen_by_name_and_unknown_names_refused(features_file):
    m = read_osm(features_file, f"{ORIGIN[0]},{ORIGIN[1]}", progress=False, feature_classes=["tree"])
    assert [f.cls for f in m.features] == ["tree"]
    with pytest.raises(InputError, match=r"unknown feature classes \['lamp'\]"):
        read_osm(features_file, f"{ORIGIN[0]},{ORIGIN[1]}", progress=False, feature_classes=["lamp"])


def _px(grid: GridSpec, e: float, n: float) -> tuple[int, int]:
    """(row, column) of the pixel holding world (e, n) in the tile at the origin facing east."""
    return math.floor(grid.height / 2 - e / grid.mpp), math.floor(grid.width / 2 - n / grid.mpp)


@pytest.mark.parametrize("wide", [False, True])
def test_each_feature_class_is_drawn_where_the_map_puts_it(features_file, wide):
    m = read_osm(features_file, f"{ORIGIN[0]},{ORIGIN[1]}", progress=False)
    grid = GridSpec(160, 160, 0.5)
    tile = rasterize_tile(m, 0.0, 0.0, 0.0, grid, road_width_m=5.0 if wide else None, classes=ALL_CLASSES)
    ch = {name: tile[ALL_CLASSES.index(name)] for name in ALL_CLASSES}
    for cls, (e, n) in {"tree": (10, 0), "pole": (-10, 5), "crossing": (0, -10), "parking": (30, 30)}.items():
        assert ch[cls][_px(grid, e, n)] == 1, cls
    # Discs of the class's diameter: pi d^2 / 4 in pixels, to the pixel grid's rounding.
    for cls in ("tree", "pole", "crossing"):
        d_px = FEATURE_CLASSES[cls].size_m / grid.mpp
        assert abs(ch[cls].sum() - math.pi * d_px**2 / 4) <= 2 * d_px, cls
    # Lines: 1 px wide in the map input, bands of their class's width in the targets.
    for cls, n in (("footway", 20.0), ("barrier", -20.0)):
        column = _px(grid, 0.0, n)[1]
        across = ch[cls][grid.height // 2]
        width_px = max(1, round(FEATURE_CLASSES[cls].size_m / grid.mpp)) if wide else 1
        assert across[column] == 1 and abs(int(across.sum()) - width_px) <= 1, cls
    green = ch["green"]
    assert green[_px(grid, -30, 30)] == 0 and green[_px(grid, -30, 34)] == 1  # hole and ring
    assert abs(green.sum() * grid.mpp**2 - 128.0) < 6.0
    assert ch["road"].sum() > 0 and ch["building"].sum() == 0


def test_a_city_raster_of_every_class_cuts_the_tiles_drawn_directly_and_survives_a_round_trip(
    features_file, tmp_path
):
    m = read_osm(features_file, f"{ORIGIN[0]},{ORIGIN[1]}", progress=False)
    grid = GridSpec(96, 96, 0.5)
    raster = CityRaster.build(m, grid.mpp, classes=ALL_CLASSES, oversample=2)
    raster.save(tmp_path / "c.npz")
    loaded = CityRaster.load(tmp_path / "c.npz")
    assert sorted(loaded.lines) == ["barrier", "footway", "road"]
    for yaw in (0.0, 0.7):
        direct = rasterize_tile(m, 3.0, 2.0, yaw, grid, classes=ALL_CLASSES)
        for r in (raster, loaded):
            cut = r.tile(3.0, 2.0, yaw, grid)
            for c, name in enumerate(ALL_CLASSES):
                union = (cut[c] | direct[c]).sum()
                assert union == 0 or (cut[c] & direct[c]).sum() / union > 0.8, (name, yaw)
