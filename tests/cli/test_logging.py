"""Results on stdout, messages through ``logging`` on stderr: ``-q`` keeps only warnings, ``-v`` adds
debug messages, and progress bars draw nothing into a stream that is not a terminal."""

import logging

import pytest

from holo.cli.main import main
from holo.log import LOGGER, progress_bar, setup, verbosity_level

HELSINKI = "src/holo/assets/helsinki.osm.pbf"
CACHE = ["osm", "cache", HELSINKI, "--origin", "60.1699,24.9384", "--road-width-m", "5"]


@pytest.mark.parametrize("where", ["before", "after"])
def test_quiet_keeps_the_messages_out_and_the_results_in(capsys, tmp_path, where):
    out = tmp_path / "c.npz"
    assert main([*CACHE, "--out", str(out)]) == 0
    default = capsys.readouterr()
    assert f"wrote {out}" in default.err and not default.out
    argv = ["-q", *CACHE, "--out", str(out)] if where == "before" else [*CACHE, "--out", str(out), "-q"]
    assert main(argv) == 0
    quiet = capsys.readouterr()
    assert quiet.err == "" and quiet.out == ""
    # A result is printed whatever the verbosity.
    assert main(["-q", "osm", "info", HELSINKI, "--origin", "60.1699,24.9384"]) == 0
    assert "elements:" in capsys.readouterr().out


def test_verbose_shows_debug_messages_and_warnings_always_show(capsys):
    setup(verbosity_level(verbose=1))
    log = logging.getLogger(f"{LOGGER}.test")
    log.debug("a detail")
    log.warning("a problem")
    err = capsys.readouterr().err
    assert "holo: debug: holo.test: a detail" in err and "holo: warning: a problem" in err
    setup(verbosity_level(quiet=1))
    log.info("progress")
    log.warning("still shown")
    err = capsys.readouterr().err
    assert "progress" not in err and "holo: warning: still shown" in err
    setup(logging.INFO)


def test_progress_bars_write_no_carriage_returns_off_a_terminal(capsys):
    setup(logging.INFO)
    for _ in progress_bar(range(50), desc="work"):
        pass
    assert "\r" not in capsys.readouterr().err  # pytest's captured stderr is not a terminal
