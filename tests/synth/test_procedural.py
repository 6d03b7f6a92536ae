"""Procedural cities: the presets are different kinds of city, each a valid world with its map features."""

from collections import Counter
from dataclasses import replace

import numpy as np
import pytest
import shapely

from holo.cli.synth import PRESET_NAMES
from holo.osm.classes import FEATURE_CLASSES
from holo.synth.placement import FeatureLayout
from holo.synth.procedural import PRESETS, ProceduralConfig, preset, procedural_city
from holo.synth.world import WorldConfig, road_width


def _stats(name: str, seed: int = 3) -> dict[str, float]:
    roads, buildings, _ = procedural_city(seed, PRESETS[name])
    extent = shapely.MultiLineString([r.coords for r in roads]).envelope
    lengths = [r.line.length for r in roads]
    return {
        "cover": shapely.union_all([b.polygon for b in buildings]).area / extent.area,
        "footprint": float(np.median([b.polygon.area for b in buildings])),
        "height": float(np.median([b.height for b in buildings])),
        "street": float(np.percentile(lengths, 90)),
        "n": len(buildings),
    }


def test_cli_names_every_preset_and_dense_is_the_default():
    assert PRESET_NAMES == tuple(PRESETS)
    assert PRESETS["dense"] == ProceduralConfig()


def test_presets_are_unlike_each_other():
    s = {name: _stats(name) for name in PRESETS}
    # A European centre is built up; a US grid and a suburb are mostly yards and streets.
    assert s["dense"]["cover"] > 2 * s["us-grid"]["cover"] > 2 * 0.5 * s["suburb"]["cover"]
    assert s["us-grid"]["height"] <= 6.0 and s["suburb"]["height"] <= 6.0 < s["dense"]["height"]
    # Industrial halls are an order of magnitude larger than houses.
    assert s["industrial"]["footprint"] > 8 * s["us-grid"]["footprint"]
    # US blocks are long: their long sides are longer than any street of a dense centre.
    assert s["us-grid"]["street"] > 1.3 * s["dense"]["street"]


@pytest.mark.parametrize("name", list(PRESETS))
def test_buildings_stand_off_the_carriageway_and_apart(name):
    roads, buildings, _ = procedural_city(5, PRESETS[name])
    assert len(buildings) > 20 and len(roads) > 10
    cfg = WorldConfig()
    clear = PRESETS[name].street_clearance
    carriageway = shapely.union_all([r.line.buffer(road_width(r, cfg) / 2 + clear) for r in roads])
    polys = [b.polygon for b in buildings]
    assert not any(p.intersects(carriageway) for p in polys)
    tree = shapely.STRtree(polys)
    overlaps = [(i, j) for i, j in zip(*tree.query(polys, predicate="overlaps"), strict=True) if i != j]
    assert not overlaps
    levels = np.array([int(b.tags["building:levels"]) for b in buildings])
    lo, hi = PRESETS[name].levels
    assert levels.min() >= lo and levels.max() <= hi


_GEOMETRY = {"point": ("Point",), "line": ("LineString",), "area": ("Polygon",)}


def _kind(f) -> str:
    """A feature's class with its main tag, e.g. ``pole:street_lamp``."""
    key = {"pole": "highway", "barrier": "barrier", "green": None}.get(f.cls)
    if f.cls == "green":
        return "green:" + ("park" if "leisure" in f.tags else "grass")
    return f"{f.cls}:{f.tags[key]}" if key else f.cls


@pytest.mark.parametrize("name", list(PRESETS))
def test_features_are_tagged_off_buildings_and_off_the_carriageway(name):
    roads, buildings, features = procedural_city(5, PRESETS[name])
    assert len(features) > 100
    ids = [f.osm_id for f in features]
    assert len(set(ids)) == len(ids)
    for f in features:
        fc = FEATURE_CLASSES[f.cls]
        assert fc.matches(f.tags), f
        assert f.geometry.geom_type in _GEOMETRY[fc.geometry] and f.geometry.is_valid, f
    built = shapely.union_all([b.polygon for b in buildings])
    shapely.prepare(built)
    assert not shapely.intersects(built, [f.geometry for f in features]).any()
    cfg = WorldConfig()
    carriageway = shapely.union_all([r.line.buffer(road_width(r, cfg) / 2) for r in roads])
    standing = [f.geometry for f in features if f.cls in ("tree", "pole")]
    assert shapely.distance(carriageway, standing).min() >= cfg.kerb_clearance - 1e-6
    # Crossings lie on a carriageway.
    assert shapely.contains(carriageway, [f.geometry for f in features if f.cls == "crossing"]).all()
    # OSM lacks about 30 % of the street furniture and 10 % of the rest.
    street = [f.mapped for f in features if f.cls in ("tree", "pole")]
    other = [f.mapped for f in features if f.cls not in ("tree", "pole")]
    assert 0.55 < np.mean(street) < 0.85 and 0.8 < np.mean(other) <= 1.0
    again = procedural_city(5, PRESETS[name])[2]
    assert [(f.cls, f.geometry.wkb, f.tags, f.mapped) for f in again] == [
        (f.cls, f.geometry.wkb, f.tags, f.mapped) for f in features
    ]


def test_presets_place_their_own_features():
    kinds = {name: Counter(_kind(f) for f in procedural_city(3, PRESETS[name])[2]) for name in PRESETS}
    for name, k in kinds.items():
        assert k["pole:street_lamp"] > 30 and k["footway"] > 30 and k["crossing"] > 0, (name, k)
        assert k["pole:traffic_signals"] > 0, (name, k)
    for name in ("us-grid", "suburb"):  # houses with yards: grass, fences and hedges, trees in them
        k = kinds[name]
        assert k["green:grass"] > 50 and k["barrier:fence"] > 20 and k["barrier:hedge"] > 20, (name, k)
        assert k["tree"] > 3 * kinds["dense"]["tree"], (name, k)
    assert kinds["industrial"]["parking"] > 3 * kinds["us-grid"]["parking"]
    assert kinds["industrial"]["green:grass"] == 0 and kinds["dense"]["barrier:fence"] == 0
    assert all(kinds[name]["green:park"] > 0 for name in ("dense", "us-grid", "suburb"))


def test_street_furniture_is_irregular():
    """No two kerbs alike: tree gaps vary along a street, and tree-lined streets alternate with bare ones."""
    roads, _, features = procedural_city(3, PRESETS["us-grid"])
    trees = shapely.MultiPoint([f.geometry for f in features if f.cls == "tree"])
    cfg = WorldConfig()
    gaps, per_side = [], []
    for r in roads:
        w = road_width(r, cfg)
        for side in (-1, 1):
            kerb = shapely.offset_curve(r.line, side * (w / 2 + 1.6))
            near = [p for p in trees.geoms if kerb.distance(p) < 0.6]
            per_side.append(len(near) / kerb.length)
            s = np.sort([kerb.project(p) for p in near])
            gaps.extend(np.diff(s))
    gaps = np.asarray(gaps)
    assert len(gaps) > 100 and gaps.std() / gaps.mean() > 0.3
    per_side = np.asarray(per_side)
    assert (per_side == 0).sum() >= 2 and (per_side > 0.04).sum() >= 10
    lamps = np.array([f.geometry.coords[0] for f in features if f.tags.get("highway") == "street_lamp"])
    d = np.linalg.norm(lamps[:, None] - lamps[None], axis=-1)
    np.fill_diagonal(d, np.inf)
    nearest = d.min(1)
    assert nearest.std() > 2.0  # jittered spacing and missing lamps


def test_features_leave_streets_and_buildings_as_they_were():
    cfg = replace(PRESETS["us-grid"], features=replace(PRESETS["us-grid"].features, park_blocks=0.0))
    bare = replace(
        cfg,
        features=FeatureLayout(street_trees=0.0, park_blocks=0.0, empty_lot_park=0.0, empty_lot_parking=0.0),
    )
    a, b = procedural_city(4, cfg), procedural_city(4, bare)
    assert [r.coords.tolist() for r in a[0]] == [r.coords.tolist() for r in b[0]]
    assert [x.polygon.wkb for x in a[1]] == [x.polygon.wkb for x in b[1]]
    assert len(a[2]) > len(b[2])
    # A park block holds no building.
    parks = replace(cfg, features=replace(cfg.features, park_blocks=0.5))
    _, buildings, features = procedural_city(4, parks)
    assert len(buildings) < len(a[1])
    park = shapely.union_all([f.geometry for f in features if f.tags.get("leisure") == "park"])
    assert park.area > 5000 and not any(park.intersects(x.polygon) for x in buildings)


def test_preset_overrides_and_bad_values():
    assert preset("us-grid", blocks=(2, 2)).blocks == (2, 2)
    with pytest.raises(ValueError, match="unknown procedural preset 'moon'"):
        preset("moon")
    with pytest.raises(ValueError, match="lot_gap"):
        ProceduralConfig(lot_gap=(3.0, 1.0))
    with pytest.raises(ValueError, match="street_trees"):
        FeatureLayout(street_trees=1.5)
    with pytest.raises(ValueError, match="lamp_spacing"):
        FeatureLayout(lamp_spacing=(0.0, 10.0))


def test_synth_refuses_a_preset_without_procedural(tmp_path, capsys):
    from holo.cli.main import main

    assert main(["synth", "--osm", "x.osm", "--preset", "suburb", "--out", str(tmp_path / "d")]) != 0
    assert "--preset chooses a procedural city" in capsys.readouterr().err


def test_a_uniform_subdivision_repeats_one_house_on_every_lot_and_differs_only_in_its_features():
    _, buildings, features = procedural_city(5, PRESETS["us-uniform"])
    sizes = {tuple(np.round(np.ptp(np.asarray(b.polygon.exterior.coords), 0), 1)) for b in buildings}
    assert len(sizes) == 1  # one footprint, at one orientation
    # Along a block face the houses follow one another every lot width (the block split evenly).
    xs = np.sort(
        [
            b.polygon.centroid.x
            for b in buildings
            if abs(b.polygon.centroid.y - buildings[0].polygon.centroid.y) < 1
        ]
    )
    steps = np.round(np.diff(xs), 1)
    values, counts = np.unique(steps, return_counts=True)
    lot = values[counts.argmax()]
    assert 16.0 <= lot <= 18.0 and counts.max() > 0.8 * len(steps)  # the rest: across a street
    trees = [f for f in features if f.cls == "tree"]
    assert len(trees) > 100 and len({f.cls for f in features}) >= 5
