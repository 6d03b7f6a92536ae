import math

import cv2
import numpy as np
import pytest
from osm_fixtures import HELSINKI

from holo.cli.main import main
from holo.geometry import GridSpec
from holo.osm import CityRaster, rasterize_tile, read_osm

ORIGIN = "60.1716,24.9443"


def run(capsys, *argv: str) -> tuple[int, str, str]:
    rc = main(["osm", *argv])
    out, err = capsys.readouterr()
    return rc, out, err


def test_info_prints_counts_bbox_and_classes(capsys, helsinki):
    rc, out, _ = run(capsys, "info", str(HELSINKI), "--origin", ORIGIN)
    assert rc == 0
    s = helsinki.stats
    assert f"{s.nodes} nodes, {s.ways} ways, {s.relations} relations" in out
    assert f"roads:      {s.roads} (" in out and f"primary {s.roads_by_class['primary']}" in out
    assert (
        f"buildings:  {s.buildings} ({s.buildings_from_ways} ways, {s.buildings_from_relations} multipolygons)"
        in out
    )
    assert f"{s.dropped_missing_nodes} ways with missing nodes" in out
    assert "bbox (deg): lat 60.16" in out and "tile channels road, building" in out


def test_rasterize_npy_matches_the_library(capsys, helsinki, tmp_path):
    out = tmp_path / "tile.npy"
    argv = ["rasterize", str(HELSINKI), "--origin", ORIGIN, "--center", "12.5,-40", "--yaw", "30"]
    rc, _, text = run(
        capsys, *argv, "--size-m", "64", "--mpp", "0.5", "--road-width-m", "5", "--out", str(out)
    )
    assert rc == 0 and "[2, 128, 128]" in text
    expected = rasterize_tile(
        helsinki, 12.5, -40.0, math.radians(30), GridSpec(128, 128, 0.5), road_width_m=5.0
    )
    np.testing.assert_array_equal(np.load(out), expected)


def test_rasterize_png_is_coloured(capsys, tmp_path):
    out = tmp_path / "tile.png"
    rc, _, _ = run(
        capsys, "rasterize", str(HELSINKI), "--origin", ORIGIN, "--center", "0,0", "--out", str(out)
    )
    img = cv2.imread(str(out))
    assert rc == 0 and img.shape == (256, 256, 3)
    colours = {tuple(c) for c in img.reshape(-1, 3)}
    assert {(255, 255, 255), (160, 160, 160), (40, 40, 200)} <= colours  # BGR: background, buildings, roads


def test_cache_command_writes_a_loadable_cache(capsys, tmp_path):
    out = tmp_path / "c.npz"
    rc, text, err = run(
        capsys, "cache", str(HELSINKI), "--origin", ORIGIN, "--road-width-m", "5", "--out", str(out)
    )
    assert rc == 0 and "wrote" in err and "wrote" not in text  # a message, not a result
    cache = CityRaster.load(out)
    assert cache.road_width_m == 5.0 and cache.data.shape[2] == 2


@pytest.mark.parametrize(
    ("argv", "message"),
    [
        (["info", str(HELSINKI), "--origin", "gotham"], "unknown origin 'gotham'"),
        (["info", str(HELSINKI), "--origin", "boston-seaport"], "km from the data"),
        (["info", "/nonexistent.osm.pbf"], "no such OSM file"),
        (["info", str(HELSINKI), "--offset-m", "1,2"], "--offset-m needs --origin"),
        (
            ["rasterize", str(HELSINKI), "--origin", ORIGIN, "--center", "1", "--out", "x.npy"],
            "--center must be",
        ),
        (
            ["rasterize", str(HELSINKI), "--origin", ORIGIN, "--center", "0,0", "--out", "x.jpg"],
            "expected a .npy",
        ),
        (
            [
                "rasterize",
                str(HELSINKI),
                "--origin",
                ORIGIN,
                "--center",
                "0,0",
                "--mpp",
                "0.3",
                "--out",
                "x.npy",
            ],
            "whole number",
        ),
        (
            [
                "rasterize",
                str(HELSINKI),
                "--origin",
                ORIGIN,
                "--center",
                "0,0",
                "--classes",
                "rail",
                "--out",
                "x.npy",
            ],
            "unknown map classes",
        ),
    ],
)
def test_bad_input_is_one_line_error(capsys, argv, message):
    rc, _, err = run(capsys, *argv)
    assert rc == 1 and message in err and err.count("\n") == 1 and "Traceback" not in err


def test_offset_shifts_the_frame(capsys):
    base, shifted = read_osm(HELSINKI, ORIGIN), None
    rc, out, _ = run(capsys, "info", str(HELSINKI), "--origin", ORIGIN, "--offset-m", "100,-50")
    assert rc == 0
    shifted = f"x {base.bounds[0] + 100:.1f} .. {base.bounds[2] + 100:.1f}, y {base.bounds[1] - 50:.1f}"
    assert shifted in out


def test_outside_tile_warns_and_writes_zeros(capsys, tmp_path):
    out = tmp_path / "far.npy"
    with pytest.warns(UserWarning, match="outside"):
        rc, _, _ = run(
            capsys, "rasterize", str(HELSINKI), "--origin", ORIGIN, "--center", "5000,0", "--out", str(out)
        )
    assert rc == 0 and not np.load(out).any()


def test_negative_values_in_the_readmes_syntax_are_accepted(capsys, tmp_path):
    """``--center -30,40`` and ``--offset-m -5,5`` once failed: argparse took them for options. They
    must give exactly the tile of the unambiguous ``--center=-30,40`` form."""
    spaced, joined = tmp_path / "a.npy", tmp_path / "b.npy"
    common = ["rasterize", str(HELSINKI), "--origin", ORIGIN, "--size-m", "64", "--mpp", "1"]
    rc, _, err = run(capsys, *common, "--offset-m", "-5,5", "--center", "-30,40", "--out", str(spaced))
    assert rc == 0, err
    rc, _, err = run(capsys, *common, "--offset-m=-5,5", "--center=-30,40", "--out", str(joined))
    assert rc == 0, err
    np.testing.assert_array_equal(np.load(spaced), np.load(joined))
    assert np.load(spaced).any()
