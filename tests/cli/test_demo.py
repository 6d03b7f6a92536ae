import json

from holo.cli.demo import SHIPPED_CHECKPOINT
from holo.cli.main import main


def test_demo_end_to_end_on_a_reduced_sample_count(tmp_path, capsys):
    """`make demo` in small: render, load the shipped checkpoint, localize, table, figure; then reuse."""
    assert SHIPPED_CHECKPOINT.is_file() and SHIPPED_CHECKPOINT.stat().st_size < 30 * 2**20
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
    assert main(args) == 0
    text = capsys.readouterr().out
    assert "HOLO (shipped)" in text and "R@1m" in text
    report = json.loads((tmp_path / "out" / "metrics.json").read_text())
    assert report["n"] == 4
    assert (tmp_path / "out" / "localization_000.png").stat().st_size > 20_000
    assert main(args) == 0
    assert "reusing" in capsys.readouterr().out
