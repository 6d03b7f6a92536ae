import pytest

from holo.cli.demo import corner_noise_study
from holo.cli.main import main


def test_help_and_version(capsys):
    with pytest.raises(SystemExit) as e:
        main(["--version"])
    assert e.value.code == 0
    assert "holo" in capsys.readouterr().out
    assert main([]) == 2


def test_corner_noise_study_is_exact_without_noise_and_degrades_with_it():
    rows = corner_noise_study(200, (0.0, 2.0))
    exact, noisy = rows["corner noise 0 px"], rows["corner noise 2 px"]
    assert exact["ape_m"] < 1e-6 and exact["aoe_deg"] < 1e-6
    assert 0.3 < noisy["ape_m"] < 3.0
    assert noisy["position_recall"]["1"] < 100.0
