"""Map features in the true world: kept by the world builder, standing off the carriageway, meshed and
painted where they are, and written to the true-world and SD-map OSM files (read back with pyosmium)."""

from __future__ import annotations

import numpy as np
import osmium
import pytest
import shapely

from holo.errors import InputError
from holo.geometry import LocalENU
from holo.osm.classes import FEATURE_CLASSES
from holo.osm.types import Building, MapFeature, Road
from holo.synth.sdmap import TRUE_WORLD, ErrorModel, write_sdmap
from holo.synth.world import CLASSES, WorldConfig, build_world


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


ORIGIN = (60.1699, 24.9384)


class _Elements(osmium.SimpleHandler):
    """Tagged nodes and ways of an OSM file, read with pyosmium alone, in the ENU frame about ORIGIN."""

    def __init__(self) -> None:
        super().__init__()
        self.enu = LocalENU(*ORIGIN)
        self.at: dict[int, np.ndarray] = {}
        self.nodes: list[tuple[dict, np.ndarray]] = []
        self.ways: list[tuple[dict, list[int]]] = []

    def node(self, n) -> None:
        xy = self.enu.to_enu_2d(np.array([n.location.lat]), np.array([n.location.lon]))[0]
        self.at[n.id] = xy
        if len(n.tags):
            self.nodes.append((dict(n.tags), xy))

    def way(self, w) -> None:
        self.ways.append((dict(w.tags), [n.ref for n in w.nodes]))

    def way_xy(self, refs: list[int]) -> np.ndarray:
        return np.array([self.at[r] for r in refs])


def _read(path) -> _Elements:
    h = _Elements()
    h.apply_file(str(path))
    return h


def _check_written(h: _Elements, features: list[MapFeature], shift: np.ndarray, tol: float) -> None:
    """Each feature is one element with its tags, at its place (shifted by the drift) to ``tol``."""
    feature_ways = [(t, refs) for t, refs in h.ways if "highway" not in t or t["highway"] == "footway"]
    assert len(h.nodes) + len(feature_ways) == len(features)
    for f in features:
        if f.geometry.geom_type == "Point":
            (xy,) = [xy for tags, xy in h.nodes if tags == f.tags]
            assert np.hypot(*(xy - np.asarray(f.geometry.coords[0]) - shift)) < tol, f
            continue
        (refs,) = [refs for tags, refs in feature_ways if tags == f.tags]
        xy = h.way_xy(refs)
        if f.geometry.geom_type == "Polygon":
            assert refs[0] == refs[-1]  # a closed way
            want = np.asarray(f.geometry.exterior.coords)[:-1]
            xy = xy[:-1]
        else:
            want = np.asarray(f.geometry.coords)
        assert len(xy) == len(want), f
        # Every vertex has its node (rings may start anywhere).
        d = np.linalg.norm(xy[:, None] - want[None] - shift, axis=-1)
        assert d.min(1).max() < tol and d.min(0).max() < tol, f


def test_true_world_file_holds_every_feature_where_it_is(tmp_path):
    w = build_world(_roads(), [], seed=0, features=one_of_each())
    rec = write_sdmap(w, ORIGIN, tmp_path / "truth.osm", TRUE_WORLD, np.random.default_rng(0))
    assert rec["features_total"] == 7 and rec["features_dropped"] == 0 and rec["features_unmapped"] == 0
    h = _read(tmp_path / "truth.osm")
    _check_written(h, w.features, np.zeros(2), 0.01)
    assert {t.get("highway") for t, _ in h.ways if "highway" in t} == {"residential", "footway"}


def test_sd_map_drifts_jitters_and_leaves_out_unmapped_features(tmp_path):
    w = build_world(_roads(), [], seed=0, features=one_of_each())
    model = ErrorModel(
        drift_m=(3.0, -2.0), jitter_m=0.2, drop_roads=0.0, drop_buildings=0.0, drop_features=0.0
    )
    rec = write_sdmap(w, ORIGIN, tmp_path / "sd.osm", model, np.random.default_rng(1))
    assert rec["features_unmapped"] == 1 and rec["features_dropped"] == 0
    mapped = [f for f in w.features if f.mapped]
    assert len(mapped) == 6
    _check_written(_read(tmp_path / "sd.osm"), mapped, np.array([3.0, -2.0]), 1.0)


def test_sd_map_drops_features_and_keeps_roads_as_without_them(tmp_path):
    trees = [MapFeature(k, "tree", shapely.Point(k, 12.0), {"natural": "tree"}) for k in range(1, 200, 2)]
    with_trees = build_world(_roads(), [], seed=0, features=trees)
    bare = build_world(_roads(), [], seed=0)
    model = ErrorModel(jitter_m=0.5, drop_features=0.5)
    rec = write_sdmap(with_trees, ORIGIN, tmp_path / "a.osm", model, np.random.default_rng(2))
    write_sdmap(bare, ORIGIN, tmp_path / "b.osm", model, np.random.default_rng(2))
    a, b = _read(tmp_path / "a.osm"), _read(tmp_path / "b.osm")
    kept = len(with_trees.features) - rec["features_dropped"]
    assert len(a.nodes) == kept and 0.3 < kept / len(with_trees.features) < 0.7
    # The features' random draws come after the roads': the roads' nodes are where they were.
    ra = [a.way_xy(refs) for t, refs in a.ways if "highway" in t]
    rb = [b.way_xy(refs) for t, refs in b.ways if "highway" in t]
    assert len(ra) == len(rb) and all(np.array_equal(x, y) for x, y in zip(ra, rb, strict=True))


def test_error_model_checks_the_feature_drop():
    with pytest.raises(InputError, match="drop_features"):
        ErrorModel(drop_features=1.0)


def test_a_world_from_osm_keeps_its_features(tmp_path):
    """A procedural world's true-world file read back as an OSM extract: the same features, tagged and
    placed as they were (in the extract's own frame)."""
    from collections import Counter

    from holo.synth.procedural import preset
    from holo.synth.sources import from_osm, procedural

    src = procedural(3, preset("us-grid", blocks=(2, 2)), name="us-grid")
    write_sdmap(src.world, src.origin, tmp_path / "t.osm", TRUE_WORLD, np.random.default_rng(0))
    back = from_osm(tmp_path / "t.osm", seed=0)
    assert back.info["features"] == len(src.world.features) > 100
    kinds = lambda w: Counter((f.cls, tuple(sorted(f.tags.items()))) for f in w.features)  # noqa: E731
    assert kinds(back.world) == kinds(src.world)
    trees = [
        np.array([f.geometry.coords[0] for f in w.features if f.cls == "tree"])
        for w in (src.world, back.world)
    ]
    shift = trees[1].mean(0) - trees[0].mean(0)
    d = np.linalg.norm(trees[0][:, None] + shift - trees[1][None], axis=-1)
    assert d.min(1).max() < 0.05


def _pixel(cam, pose: np.ndarray, xyz) -> tuple[int, int]:
    """(row, column) where the world point ``xyz`` projects in ``cam`` of an ego at ``pose``."""
    c, s = np.cos(pose[2]), np.sin(pose[2])
    yaw = np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])
    ego = yaw.T @ (np.asarray(xyz, float) - [pose[0], pose[1], 0.0])
    uvw = cam.intrinsic @ (cam.rotation_matrix.T @ (ego - cam.translation))
    assert uvw[2] > 0
    return round(uvw[1] / uvw[2]), round(uvw[0] / uvw[2])


def test_trees_and_poles_are_rendered_with_their_class():
    from holo.synth.lighting import sample_lighting
    from holo.synth.render import Renderer, ground_raster
    from holo.synth.rig import nuscenes_rig

    roads = [Road(1, "residential", np.array([[0.0, 0.0], [200.0, 0.0]]))]
    feats = [
        MapFeature(1, "tree", shapely.Point(40.0, 6.0), {"natural": "tree"}),
        MapFeature(2, "pole", shapely.Point(30.0, -5.0), {"highway": "street_lamp"}),
        MapFeature(3, "crossing", shapely.Point(24.0, 0.0), {"highway": "crossing"}),
        MapFeature(4, "green", shapely.box(20.0, 10.0, 60.0, 30.0), {"leisure": "park"}),
    ]
    cfg = WorldConfig(parked_car_fraction=0.0)
    worlds = [build_world(roads, [], seed=0, cfg=cfg, features=f) for f in (feats, [])]
    cams = nuscenes_rig(320, 180)
    front = cams[0]
    pose = np.array([10.0, -1.6, 0.0])
    light = sample_lighting(np.random.default_rng(0), "day")
    frames = []
    for w in worlds:
        r = Renderer(w, cams, w.parked_cars, seed=0)
        g = ground_raster(w, (-50.0, -100.0, 250.0, 100.0), 0.1)
        frames.append(r.render(pose, np.zeros((0, 3)), np.zeros(0), light, g, np.random.default_rng(0)))
    with_f, without = frames
    sem = with_f.semantic[0]
    props = worlds[0].props
    top = props.vertices[props.faces[props.face_class == CLASSES["tree"]]][..., 2].max()
    # The crown, the trunk at 1 m, the lamp post at 3 m, a stripe of the crossing, the park's grass.
    for xyz, cls in (
        ((40.0, 6.0, top - 1.0), "tree"),
        ((40.0, 6.0, 1.0), "tree"),
        ((30.0, -5.0, 3.0), "pole"),
        ((24.0, 0.3, 0.0), "crossing"),
        ((45.0, 20.0, 0.0), "grass"),
    ):
        v, u = _pixel(front, pose, xyz)
        patch = sem[v - 1 : v + 2, u - 1 : u + 2]
        assert (patch == CLASSES[cls]).any(), (cls, patch)
    base = without.semantic[0]
    for cls in ("tree", "pole", "crossing", "grass"):
        assert (sem == CLASSES[cls]).sum() > 3 and not (base == CLASSES[cls]).any(), cls
    changed = np.abs(with_f.rgb[0].astype(int) - without.rgb[0].astype(int)).sum(-1) > 30
    assert changed[sem == CLASSES["tree"]].mean() > 0.8
