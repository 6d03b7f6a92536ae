import bz2
import gzip
import math

import numpy as np
import osmium
import pytest
import shapely
from osm_fixtures import HELSINKI, HELSINKI_ORIGIN, write_xml

from holo.errors import InputError
from holo.osm import DEFAULT_ROAD_CLASSES, read_osm
from holo.osm.reader import _is_underground

# Nodes on a 0.0001 deg grid near Helsinki; way/relation members chosen to exercise every rule.
SMALL = """
<node id="1" lat="60.1700" lon="24.9400"/><node id="2" lat="60.1705" lon="24.9400"/>
<node id="3" lat="60.1705" lon="24.9410"/>
<node id="4" lat="60.1710" lon="24.9420"/><node id="5" lat="60.1710" lon="24.9425"/>
<node id="6" lat="60.1713" lon="24.9425"/>
<node id="7" lat="60.1720" lon="24.9400"/><node id="8" lat="60.1720" lon="24.9420"/>
<node id="9" lat="60.1730" lon="24.9420"/><node id="10" lat="60.1730" lon="24.9400"/>
<node id="11" lat="60.1723" lon="24.9405"/><node id="12" lat="60.1723" lon="24.9415"/>
<node id="13" lat="60.1727" lon="24.9415"/><node id="14" lat="60.1727" lon="24.9405"/>
<way id="10"><nd ref="1"/><nd ref="2"/><nd ref="3"/>
  <tag k="highway" v="residential"/><tag k="lanes" v="2"/><tag k="width" v="6.5 m"/><tag k="oneway" v="yes"/></way>
<way id="11"><nd ref="2"/><nd ref="99"/><tag k="highway" v="primary"/></way>
<way id="12"><nd ref="1"/><nd ref="3"/><tag k="highway" v="primary"/><tag k="layer" v="-1"/></way>
<way id="13"><nd ref="1"/><nd ref="3"/><tag k="highway" v="footway"/></way>
<way id="14"><nd ref="3"/><nd ref="4"/><tag k="highway" v="service"/></way>
<way id="20"><nd ref="4"/><nd ref="5"/><nd ref="6"/><nd ref="4"/><tag k="building" v="yes"/><tag k="height" v="12"/></way>
<way id="21"><nd ref="4"/><nd ref="98"/><nd ref="6"/><nd ref="4"/><tag k="building" v="yes"/></way>
<way id="22"><nd ref="7"/><nd ref="8"/><nd ref="9"/><nd ref="10"/><nd ref="7"/></way>
<way id="23"><nd ref="11"/><nd ref="12"/><nd ref="13"/><nd ref="14"/><nd ref="11"/></way>
<way id="24"><nd ref="4"/><nd ref="5"/><nd ref="6"/><tag k="building" v="yes"/></way>
<way id="25"><nd ref="4"/><nd ref="5"/><nd ref="6"/><nd ref="4"/><tag k="building" v="no"/></way>
<relation id="30"><member type="way" ref="22" role="outer"/><member type="way" ref="23" role="inner"/>
  <tag k="type" v="multipolygon"/><tag k="building" v="yes"/><tag k="building:levels" v="4"/></relation>
<relation id="31"><member type="way" ref="22" role="outer"/><member type="way" ref="997" role="outer"/>
  <tag k="type" v="multipolygon"/><tag k="building" v="yes"/></relation>
"""


@pytest.fixture(scope="module")
def small_files(tmp_path_factory):
    d = tmp_path_factory.mktemp("osm")
    xml = write_xml(d / "small.osm", SMALL)
    (d / "small.osm.bz2").write_bytes(bz2.compress(xml.read_bytes()))
    (d / "small.osm.gz").write_bytes(gzip.compress(xml.read_bytes()))
    with osmium.SimpleWriter(str(d / "small.osm.pbf")) as writer:
        for obj in osmium.FileProcessor(str(xml)):
            writer.add(obj)
    return d


@pytest.mark.parametrize("name", ["small.osm", "small.osm.bz2", "small.osm.gz", "small.osm.pbf"])
def test_small_file_rules_in_every_format(small_files, name):
    m = read_osm(small_files / name, "60.17,24.94", progress=False)
    s = m.stats
    assert (s.nodes, s.ways, s.relations) == (14, 11, 2)
    assert [r.osm_id for r in m.roads] == [10]
    road = m.roads[0]
    assert (road.highway, road.lanes, road.width, road.oneway) == ("residential", 2, 6.5, True)
    assert road.coords.shape == (3, 2)
    assert s.dropped_missing_nodes == 2  # way 11 (road) and way 21 (building)
    assert s.skipped_underground == 1 and s.dropped_unclosed == 1 and s.dropped_incomplete_relations == 1
    assert s.roads_by_class == {"residential": 1}
    by_id = {b.osm_id: b for b in m.buildings}
    assert sorted(by_id) == [20, 30] and (s.buildings_from_ways, s.buildings_from_relations) == (1, 1)
    assert by_id[20].height == 12.0 and by_id[30].height == 12.0  # 4 levels x 3 m
    mp = by_id[30].polygon
    assert isinstance(mp, shapely.Polygon) and len(mp.interiors) == 1
    # Outer ring 0.002 deg lon x 0.001 deg lat, hole 0.001 x 0.0004; metres per degree at 60.17 N.
    lon_m, lat_m = 111_320 * math.cos(math.radians(60.1725)), 111_412
    assert mp.area == pytest.approx((0.002 * 0.001 - 0.001 * 0.0004) * lon_m * lat_m, rel=0.005)
    # First node of the road at (60.17, 24.94) is the origin.
    np.testing.assert_allclose(road.coords[0], [0.0, 0.0], atol=1e-6)
    assert m.bounds[0] == pytest.approx(0.0, abs=1e-6) and m.bounds[3] > 300


def test_custom_road_classes_and_underground_kept(small_files):
    m = read_osm(
        small_files / "small.osm", "60.17,24.94", road_classes=["primary", "footway"], skip_underground=False
    )
    assert sorted(r.osm_id for r in m.roads) == [12, 13]
    assert m.stats.skipped_underground == 0


def test_underground_rule():
    assert _is_underground({"layer": "-1"}) and _is_underground({"location": "underground"})
    assert _is_underground({"tunnel": "yes"}) and not _is_underground({"layer": "1", "bridge": "yes"})
    assert not _is_underground({"tunnel": "building_passage"}) and not _is_underground({"layer": "x"})


class _Count(osmium.SimpleHandler):
    """An independent count through pyosmium's handler API (not the FileProcessor the reader uses)."""

    def __init__(self):
        super().__init__()
        self.roads = self.building_ways = self.building_relations = self.missing = 0

    def way(self, w):
        complete = all(n.location.valid() for n in w.nodes)
        underground = w.tags.get("layer", "0").startswith("-") or w.tags.get("tunnel") in ("yes", "culvert")
        if w.tags.get("highway") in DEFAULT_ROAD_CLASSES and not underground:
            self.roads += complete
            self.missing += not complete
        if "building" in w.tags and not underground and w.is_closed():
            self.building_ways += complete
            self.missing += not complete

    def area(self, a):
        if not a.from_way() and "building" in a.tags:
            self.building_relations += 1


def test_helsinki_counts_match_an_independent_pyosmium_count(helsinki):
    c = _Count()
    c.apply_file(str(HELSINKI), locations=True)
    s = helsinki.stats
    assert (s.roads, s.buildings_from_ways, s.buildings_from_relations) == (
        c.roads,
        c.building_ways,
        c.building_relations,
    )
    assert s.dropped_missing_nodes == c.missing
    assert s.roads > 500 and s.buildings > 400
    assert sum(s.roads_by_class.values()) == s.roads and set(s.roads_by_class) <= set(DEFAULT_ROAD_CLASSES)
    xmin, ymin, xmax, ymax = helsinki.bounds
    assert 800 < xmax - xmin < 1300 and 1400 < ymax - ymin < 1900  # ~1.0 x 1.7 km
    assert all(b.polygon.is_valid or b.polygon.area > 0 for b in helsinki.buildings)


def test_data_centred_frame_when_no_origin(small_files):
    m = read_osm(small_files / "small.osm")
    assert m.alignment.name == "data-centre"
    xmin, ymin, xmax, ymax = m.bounds
    assert xmin == pytest.approx(-xmax, abs=0.01) and ymin == pytest.approx(-ymax, abs=0.01)


@pytest.mark.parametrize(
    ("content", "suffix", "match"),
    [
        (b"\x00\x01garbage" * 100, ".osm.pbf", "cannot read OSM data"),
        (None, ".osm.pbf", "cannot read OSM data"),  # truncated real extract
        (b"<osm><node id='1' lat='1' lon=", ".osm", "cannot read OSM data"),
        (
            b"<osm version='0.6'><node id='1' lat='abc' lon='24.9'/></osm>",
            ".osm",
            "wrong format for coordinate",
        ),
        (b"<osm version='0.6'><node id='1' lat='nan' lon='24.9'/></osm>", ".osm", "cannot read OSM data"),
        (b"", ".txt", "unsupported OSM file type"),
    ],
)
def test_bad_files_give_one_line_errors(tmp_path, content, suffix, match):
    path = tmp_path / f"bad{suffix}"
    path.write_bytes(HELSINKI.read_bytes()[:300_000] if content is None else content)
    with pytest.raises(InputError, match=match) as err:
        read_osm(path, HELSINKI_ORIGIN)
    assert str(path) in str(err.value) and "\n" not in str(err.value)


def test_missing_file(tmp_path):
    with pytest.raises(InputError, match="no such OSM file"):
        read_osm(tmp_path / "none.osm.pbf")


def test_origin_far_from_the_data_is_refused():
    with pytest.raises(InputError, match=r"boston-seaport.* km from the data \(centred at 60\.1"):
        read_osm(HELSINKI, "boston-seaport")
    # Within the limit (a few km) is accepted, with the offset excluded from the distance.
    m = read_osm(HELSINKI, (60.19, 24.95), max_origin_distance_m=50_000)
    assert m.bounds[3] < 0
