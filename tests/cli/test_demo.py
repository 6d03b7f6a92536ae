import json
import shutil

import pytest

from holo.assets import helsinki_osm, shipped_checkpoint
from holo.cli.demo import file_identity
from holo.cli.main import main


class _Rendered(Exception):
    """Raised by a stand-in for the renderer: the demo decided to render instead of reusing."""


def test_demo_end_to_end_on_a_reduced_sample_count(tmp_path, capsys, monkeypatch):
    """`make demo` in small: render, load the shipped checkpoint, localize, table, figure; then reuse."""
    assert shipped_checkpoint().stat().st_size < 30 * 2**20
    args = [
        "demo",
        "--scenes",
        "1",
        "--duration",
        "3",
        "--limit",
        "4",
        "--figures",
        "1",
        "--data",
        str(tmp_path / "data"),
        "--out",
        str(tmp_path / "out"),
    ]
    from holo.inference import checkpoint as checkpoint_mod

    reads = []
    real_read = checkpoint_mod.read_checkpoint
    monkeypatch.setattr(
        checkpoint_mod, "read_checkpoint", lambda *a, **k: reads.append(a) or real_read(*a, **k)
    )
    assert main(args) == 0
    assert len(reads) == 1  # the checkpoint is read once, for the table and the figures alike
    monkeypatch.setattr(checkpoint_mod, "read_checkpoint", real_read)
    text = capsys.readouterr().out
    assert "confidence" in text  # the figure's sample, printed with its confidence and spread
    assert (
        "shipped model (camera BEV + exhaustive search" in text
        and "sequence of 8 past keyframes" in text
        and "each keyframe alone" in text
    )
    assert "R@1m" in text
    report = json.loads((tmp_path / "out" / "metrics.json").read_text())
    assert report["n"] == 4 and report["single_frame"]["n"] == 4
    # The shipped model localizes: a broken checkpoint, config or preprocessing would sit at the priors.
    assert report["single_frame"]["ape_m"] < 0.5 * report["prior"]["ape_m"]
    assert report["ape_m"] < 0.5 * report["prior"]["ape_m"]
    assert (tmp_path / "out" / "localization_000.png").stat().st_size > 20_000
    stamp = json.loads((tmp_path / "data" / "holo" / "demo.json").read_text())
    assert stamp["osm"] == file_identity(helsinki_osm())
    assert main(args) == 0
    assert "reusing" in capsys.readouterr().err
    # The same bytes under another name are another OSM file: the cached dataset is not reused.
    other = shutil.copy(helsinki_osm(), tmp_path / "other.osm.pbf")

    def render_instead(*_a, **_k):
        raise _Rendered

    monkeypatch.setattr("holo.synth.sources.from_osm", render_instead)
    with pytest.raises(_Rendered):
        main([*args, "--osm", str(other)])


def test_demo_input_errors_are_one_line(tmp_path, capsys):
    out = ["--data", str(tmp_path / "data"), "--out", str(tmp_path / "out")]
    missing = tmp_path / "none.ckpt"
    assert main(["demo", "--checkpoint", str(missing), *out]) == 1
    err = capsys.readouterr().err.strip()
    assert err == f"holo demo: error: checkpoint {missing} not found"
    assert main(["demo", "--osm", str(tmp_path / "none.osm.pbf"), *out]) == 1
    assert (
        capsys.readouterr().err.strip() == f"holo demo: error: OSM file {tmp_path / 'none.osm.pbf'} not found"
    )
    # A --data directory holding something else is never replaced by the demo's dataset.
    (tmp_path / "data").mkdir()
    (tmp_path / "data" / "thesis.tex").write_text("keep me")
    assert main(["demo", *out]) == 1
    assert "is not a holo demo dataset" in capsys.readouterr().err
    assert (tmp_path / "data" / "thesis.tex").read_text() == "keep me"


def test_demo_defaults_are_relative_to_the_working_directory():
    from holo.cli.main import build_parser

    args = build_parser().parse_args(["demo"])
    assert args.data == "holo-demo/data" and args.out == "holo-demo/outputs"
    assert args.checkpoint is None and args.osm is None  # resolved from holo.assets when run
