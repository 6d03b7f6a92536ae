import pytest

from holo.cli.main import main


def test_help_and_version(capsys):
    with pytest.raises(SystemExit) as e:
        main(["--version"])
    assert e.value.code == 0
    assert "holo" in capsys.readouterr().out
    assert main([]) == 2
    with pytest.raises(SystemExit):
        main(["demo", "--bogus"])
