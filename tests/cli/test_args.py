"""Every numeric option refuses what it cannot mean (NaN, infinity, out of range) with one line naming
the option and exit status 2, before anything runs."""

import pytest

from holo.cli.args import count, non_negative, positive
from holo.cli.main import main

BAD = [
    ("synth --procedural --out {tmp}/d", "--jitter", ["inf", "nan", "-1"]),
    ("synth --procedural --out {tmp}/d", "--drift-sigma", ["inf", "nan"]),
    ("synth --procedural --out {tmp}/d", "--duration", ["inf", "0", "nan"]),
    ("synth --procedural --out {tmp}/d", "--traffic", ["1000000", "-1"]),
    ("synth --procedural --out {tmp}/d", "--scenes", ["0", "-3"]),
    ("synth --procedural --out {tmp}/d", "--drop-roads", ["1.5", "nan"]),
    ("synth --procedural --out {tmp}/d", "--val-area", ["inf"]),
    ("osm fetch --bbox 60.1,24.9,60.2,25.0 --out {tmp}/x.osm", "--max-area-km2", ["nan", "inf", "0"]),
    ("osm fetch --bbox 60.1,24.9,60.2,25.0 --out {tmp}/x.osm", "--timeout", ["inf", "0"]),
    ("osm fetch --bbox 60.1,24.9,60.2,25.0 --out {tmp}/x.osm", "--max-mb", ["inf", "-2"]),
    ("eval --checkpoint {tmp}/none.ckpt", "--sequence", ["-1"]),
    ("eval --checkpoint {tmp}/none.ckpt", "--future", ["-2"]),
    ("eval --checkpoint {tmp}/none.ckpt", "--noise-m", ["nan", "inf", "0"]),
    ("eval --checkpoint {tmp}/none.ckpt", "--workers", ["-1"]),
    ("eval --checkpoint {tmp}/none.ckpt", "--limit", ["0"]),
    ("fit-coarse --checkpoint {tmp}/none.ckpt", "--refine-iterations", ["-1"]),
    ("fit-coarse --checkpoint {tmp}/none.ckpt", "--samples", ["0"]),
    ("demo --data {tmp}/d --out {tmp}/o", "--scenes", ["0"]),
    ("export --checkpoint {tmp}/none.ckpt --onnx {tmp}/m.onnx", "--opset", ["3"]),
    ("demo --data {tmp}/d --out {tmp}/o", "--duration", ["inf"]),
]


@pytest.mark.parametrize(("command", "option", "value"), [(c, o, v) for c, o, values in BAD for v in values])
def test_a_bad_number_is_refused_by_name_before_anything_runs(command, option, value, tmp_path, capsys):
    argv = [*command.format(tmp=tmp_path).split(), option, value]
    with pytest.raises(SystemExit) as exc:
        main(argv)
    assert exc.value.code == 2
    err = capsys.readouterr().err.strip().splitlines()[-1]
    assert f"argument {option}" in err and repr(value) in err, err
    assert list(tmp_path.iterdir()) == []  # nothing written


def test_the_types_accept_their_range_and_name_it():
    assert positive()("2.5") == 2.5 and non_negative(1.0)("0") == 0.0 and count(1)("3") == 3
    assert count(0, 200)("200") == 200
    with pytest.raises(Exception, match=r"<= 200"):
        count(0, 200)("201")
    with pytest.raises(Exception, match="integer"):
        count(0)("1.5")


def test_fetch_refuses_a_nan_area_limit_from_python_too(tmp_path):
    from holo.errors import InputError
    from holo.osm.fetch import BBox, fetch_osm

    with pytest.raises(InputError, match="km²"):
        fetch_osm(BBox(-90, -180, 90, 180), tmp_path / "x.osm", max_area_km2=float("nan"))
