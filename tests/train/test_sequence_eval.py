"""``holo eval --sequence K``: sequential localization over each drive's keyframes."""

from __future__ import annotations

import json

import pytest

from holo.cli.main import main
from holo_testing import save_checkpoint, synth_config


def _eval(root, out, *extra) -> dict:
    args = ["eval", "configs/template_oracle.yaml", f"data.dataroot={root}", "--json", str(out), *extra]
    assert main(args) == 0
    return json.loads(out.read_text())


def test_sequence_eval_reports_fused_and_single_keyframe_numbers(synth_root, tmp_path, capsys):
    alone = _eval(synth_root, tmp_path / "a.json")
    capsys.readouterr()
    fused = _eval(synth_root, tmp_path / "b.json", "--sequence", "3", "sequence.odometry_noise_pct=1")
    text = capsys.readouterr().out
    assert "sequence of 3 past keyframes" in text and "each keyframe alone" in text
    assert fused["n"] == alone["n"] > 3
    assert fused["sequence"]["frames"] == 3 and fused["sequence"]["odometry_noise_pct"] == 1.0
    # Unset, temperature and floor are the search's calibration.
    assert (fused["sequence"]["temperature"], fused["sequence"]["floor"]) == (100.0, -60.0)
    # The keyframes' own estimates are the plain evaluation's, to the last digit.
    assert fused["single_frame"] == {k: alone[k] for k in fused["single_frame"]}
    assert fused["samples"]["position_m"] != alone["samples"]["position_m"]
    assert "single_frame" not in alone and "sequence" not in alone
    # The first keyframe of the drive has no past: its fused estimate is its own.
    # (the same candidate, refined on the posterior instead of the scores: equal up to rounding)
    assert fused["samples"]["position_m"][0] == pytest.approx(alone["samples"]["position_m"][0], abs=1e-4)
    # Split by how much drive came before: the bands count every keyframe once, and each drive's
    # first keyframe (nothing before it) is in the first band.
    bands = fused["by_keyframes_before"]
    assert sum(b["n"] for b in bands.values()) == fused["n"]
    assert bands["0-1"]["n"] == len(set(fused["samples"]["scene"])) == fused["drives"]["n"]
    assert "Final estimate by the keyframes before it in its drive" in text and "drives localized" in text
    before, scene = fused["samples"]["keyframes_before"], fused["samples"]["scene"]
    pairs = zip(before[:-1], before[1:], scene[:-1], scene[1:], strict=True)
    assert all(b == (b0 + 1 if s == s0 else 0) for b0, b, s0, s in pairs)


def test_sequence_fuses_the_learned_matchers_log_volume(synth_root, tmp_path):
    """The learned matcher's pose volume is a log-probability: it is fused at its own calibration, and
    its keyframes' own estimates are the plain evaluation's."""
    cfg = synth_config(synth_root, "orienternet_synth_oracle.yaml")
    ckpt = save_checkpoint(cfg, tmp_path / "matcher.ckpt")
    base = ["eval", "--checkpoint", str(ckpt), "--limit", "6"]
    assert main([*base, "--json", str(tmp_path / "a.json")]) == 0
    assert main([*base, "--json", str(tmp_path / "b.json"), "--sequence", "2"]) == 0
    alone, fused = (json.loads((tmp_path / f).read_text()) for f in ("a.json", "b.json"))
    assert (fused["sequence"]["temperature"], fused["sequence"]["floor"]) == (1.0, -20.0)
    assert fused["single_frame"] == {k: alone[k] for k in fused["single_frame"]}
    assert fused["samples"]["position_m"] != alone["samples"]["position_m"]
    assert fused["samples"]["position_m"][0] == pytest.approx(alone["samples"]["position_m"][0], abs=1e-4)


def test_sequence_needs_a_search_and_valid_settings(camera_checkpoint, synth_root, capsys):
    ckpt, _ = camera_checkpoint  # HOLO's iterative regression: no pose volume to fuse
    assert main(["eval", "--checkpoint", str(ckpt), "--sequence", "2", "--limit", "2"]) == 1
    assert "needs a model whose estimate is an exhaustive search" in capsys.readouterr().err
    bad = [
        "eval",
        "configs/template_oracle.yaml",
        f"data.dataroot={synth_root}",
        "--sequence",
        "2",
        "--limit",
        "2",
    ]
    assert main([*bad, "sequence.floor=1"]) == 1
    assert "sequence.floor" in capsys.readouterr().err
    assert main([*bad, "sequence.odometry_noise_pct=-1"]) == 1
    assert "odometry noise must be >= 0" in capsys.readouterr().err


def test_offline_smoothing_adds_the_next_keyframes(synth_root, tmp_path, capsys):
    """``--future F``: every keyframe also fused with its drive's next F keyframes. The samples keep the
    dataset's order; a drive's last keyframe, which has no future, is its online estimate."""
    every = ("--split", "all", "--limit", "14")  # two drives (the validation split is one)
    online = _eval(synth_root, tmp_path / "a.json", *every, "--sequence", "1")
    capsys.readouterr()
    smooth = _eval(synth_root, tmp_path / "b.json", *every, "--sequence", "1", "--future", "2")
    assert "sequence of 1 past and 2 next keyframes" in capsys.readouterr().out
    assert smooth["sequence"]["future"] == 2 and online["sequence"]["future"] == 0
    assert smooth["samples"]["token"] == online["samples"]["token"]
    assert smooth["single_frame"] == online["single_frame"]
    scenes, a, b = (
        online["samples"]["scene"],
        online["samples"]["position_m"],
        smooth["samples"]["position_m"],
    )
    last = [i for i in range(len(scenes)) if i + 1 == len(scenes) or scenes[i + 1] != scenes[i]]
    assert len(last) > 1
    assert all(b[i] == pytest.approx(a[i], abs=1e-6) for i in last)
    assert any(b[i] != pytest.approx(a[i], abs=1e-3) for i in range(len(a)) if i not in last)
    # Only the next keyframes: the first of a drive is no longer its own estimate alone.
    ahead = _eval(synth_root, tmp_path / "c.json", *every, "--future", "2")
    assert ahead["sequence"]["frames"] == 0 and ahead["n"] == online["n"]


def test_the_printed_spread_floor_makes_two_std_hold_95_percent(synth_root, tmp_path, capsys):
    """On the same drives, the floor holo eval prints, configured, puts 95 % of errors within 2 std."""
    first = _eval(synth_root, tmp_path / "a.json", "--sequence", "3")
    text = capsys.readouterr().out
    u = first["uncertainty"]
    floor = [u["along"]["floor_for_95_pct_m"], u["across"]["floor_for_95_pct_m"]]
    assert "systematic floor for 95 % within 2 std: sequence.spread_floor_m=" in text
    assert u["along"]["spread_floor_m"] == 0.0
    again = _eval(
        synth_root, tmp_path / "b.json", "--sequence", "3", f"sequence.spread_floor_m=[{floor[0]},{floor[1]}]"
    )
    for axis in ("along", "across"):
        assert again["uncertainty"][axis]["within_2_std_pct"] >= 95.0
        # Already calibrated: the floor to set is the one set.
        assert again["uncertainty"][axis]["floor_for_95_pct_m"] == pytest.approx(
            again["uncertainty"][axis]["spread_floor_m"], rel=1e-3
        )
    assert again["samples"]["position_m"] == first["samples"]["position_m"]  # the estimates are untouched


@pytest.mark.parametrize("bad", ["[-1,0]", "[nan,0]", "[1]", "abc"])
def test_a_bad_spread_floor_is_one_line(synth_root, tmp_path, capsys, bad):
    args = ["eval", "configs/template_oracle.yaml", f"data.dataroot={synth_root}", "--limit", "2"]
    assert main([*args, f"sequence.spread_floor_m={bad}"]) != 0
    err = capsys.readouterr().err
    assert "spread_floor_m" in err and "Traceback" not in err
