"""Map features in the true world: kept by the world builder, standing off the carriageway, meshed and
painted where they are."""

from __future__ import annotations

import numpy as np
import pytest
import shapely

from holo.osm.classes import FEATURE_CLASSES
from holo.osm.types import Building, MapFeature, Road
from holo.synth.world import CLASSES, build_world


def _roads() -> list[Road]:
    # A 6.5 m residential cross: carriageway edges at |y| = 3.25 along x and |x - 50| = 3.25 along y.
    return [
        Road(1, "residential", np.array([[0.0, 0.0], [50.0, 0.0], [100.0, 0.0]])),
        Road(2, "residential", np.array([[50.0, -50.0], [50.0, 0.0], [50.0, 50.0]])),
    ]


def one_of_each() -> list[MapFeature]:
    """One feature of every class, off the buildings of ``_roads``' world."""
    return [
        MapFeature(
            101,
            "footway",
            shapely.LineString([(10, 5), (40, 5)]),
            {"highway": "footway", "footway": "sidewalk"},
        ),
        MapFeature(102, "crossing", shapely.Point(62, 0), {"highway": "crossing", "crossing": "zebra"}),
        MapFeature(103, "parking", shapely.box(60, 15, 90, 40), {"amenity": "parking", "parking": "surface"}),
        MapFeature(104, "green", shapely.box(10, 15, 40, 40), {"leisure": "park"}, mapped=False),
        MapFeature(105, "barrier", shapely.LineString([(60, 10), (90, 10)]), {"barrier": "hedge"}),
        MapFeature(106, "tree", shapely.Point(20, 6), {"natural": "tree"}),
        MapFeature(107, "pole", shapely.Point(30, -6), {"highway": "street_lamp"}),
    ]


def test_every_feature_matches_its_class():
    for f in one_of_each():
        assert FEATURE_CLASSES[f.cls].matches(f.tags), f


def test_world_keeps_features_and_meshes_what_stands():
    plain = build_world(_roads(), [], seed=0)
    assert plain.features == [] and len(plain.props.faces) == 0
    w = build_world(_roads(), [], seed=0, features=one_of_each())
    assert [f.osm_id for f in w.features] == [f.osm_id for f in one_of_each()]
    assert not w.features[3].mapped
    # The features leave the rest of the world as it was.
    np.testing.assert_array_equal(w.parked_cars, plain.parked_cars)
    assert w.drivable.equals(plain.drivable)
    cls = set(np.unique(w.props.face_class).tolist())
    assert cls == {CLASSES["tree"], CLASSES["pole"], CLASSES["barrier"]}
    # Lamp 6-8 m (head included), tree trunk 2-3 m with a 1.5-3 m crown, hedge 1.5 m.
    for c, lo, hi in (
        ("pole", 6.0, 8.0),
        ("tree", 2.0 + 1.5 * 0.9, 3.0 + 2 * 1.3 * 3.0 * 1.12),
        ("barrier", 1.5, 1.5),
    ):
        v = w.props.vertices[w.props.faces[w.props.face_class == CLASSES[c]].ravel()]
        assert lo - 1e-6 <= v[:, 2].max() <= hi + 1e-6, c
    tree = w.props.vertices[w.props.faces[w.props.face_class == CLASSES["tree"]].ravel()]
    assert np.hypot(tree[:, 0] - 20, tree[:, 1] - 6).max() <= 3.0 * 1.12 + 1e-6
    g = w.ground_features
    assert g["grass"].equals(shapely.box(10, 15, 40, 40))
    assert g["parking"].area == pytest.approx(750.0) and 0 < g["parking_bays"].area < 0.1 * 750
    assert g["footway"].contains(shapely.Point(25, 5)) and g["footway"].area == pytest.approx(60.0)
    # Zebra: 0.5 m bars every metre across the road, 3 m along it, on the carriageway only.
    assert w.drivable.buffer(1e-6).contains(g["crossing"])
    assert g["crossing"].contains(shapely.Point(62, 0.25)) and not g["crossing"].contains(
        shapely.Point(62, 0.75)
    )
    assert g["crossing"].area == pytest.approx(6 * 0.5 * 3.0)


def test_trees_and_poles_stay_off_the_carriageway_and_out_of_buildings():
    feats = [
        MapFeature(1, "pole", shapely.Point(30, 0.4), {"highway": "traffic_signals"}),  # on the road way
        MapFeature(2, "tree", shapely.Point(70, -3.0), {"natural": "tree"}),  # on the carriageway's edge
        MapFeature(3, "tree", shapely.Point(75, 25), {"natural": "tree"}),  # inside a building
        MapFeature(4, "tree", shapely.Point(20, 8), {"natural": "tree"}),
    ]
    w = build_world(_roads(), [Building(9, shapely.box(70, 20, 80, 30), 9.0)], seed=0, features=feats)
    at = {f.osm_id: np.asarray(f.geometry.coords[0]) for f in w.features}
    assert set(at) == {1, 2, 4}
    np.testing.assert_allclose(at[1], [30, 3.25 + w.config.kerb_clearance], atol=1e-6)
    np.testing.assert_allclose(at[2], [70, -3.25 - w.config.kerb_clearance], atol=1e-6)
    np.testing.assert_allclose(at[4], [20, 8])
    for f in w.features:
        assert w.drivable.distance(f.geometry) >= w.config.kerb_clearance - 1e-6
