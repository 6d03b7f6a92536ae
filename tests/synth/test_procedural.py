"""Procedural cities: the presets are different kinds of city, each a valid world."""

import numpy as np
import pytest
import shapely

from holo.cli.synth import PRESET_NAMES
from holo.synth.procedural import PRESETS, ProceduralConfig, preset, procedural_city
from holo.synth.world import WorldConfig, road_width


def _stats(name: str, seed: int = 3) -> dict[str, float]:
    roads, buildings = procedural_city(seed, PRESETS[name])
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
    roads, buildings = procedural_city(5, PRESETS[name])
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


def test_preset_overrides_and_bad_values():
    assert preset("us-grid", blocks=(2, 2)).blocks == (2, 2)
    with pytest.raises(ValueError, match="unknown procedural preset 'moon'"):
        preset("moon")
    with pytest.raises(ValueError, match="lot_gap"):
        ProceduralConfig(lot_gap=(3.0, 1.0))


def test_synth_refuses_a_preset_without_procedural(tmp_path, capsys):
    from holo.cli.main import main

    assert main(["synth", "--osm", "x.osm", "--preset", "suburb", "--out", str(tmp_path / "d")]) != 0
    assert "--preset chooses a procedural city" in capsys.readouterr().err
