from holo.cli.main import main


def test_localize_prints_errors_and_writes_the_figure(camera_checkpoint, synth_root, tmp_path, capsys):
    ckpt, _ = camera_checkpoint
    out = tmp_path / "loc.png"
    assert (
        main(
            [
                "localize",
                "--checkpoint",
                str(ckpt),
                "--data",
                str(synth_root),
                "--sample",
                "1",
                "--out",
                str(out),
            ]
        )
        == 0
    )
    text = capsys.readouterr().out
    assert "estimate error" in text and "prior error" in text and "truth" in text
    assert out.stat().st_size > 20_000
    assert main(["localize", "--checkpoint", str(ckpt), "--data", str(synth_root), "--sample", "nope"]) == 1
    assert "neither a sample token" in capsys.readouterr().err


def test_localize_defaults_to_the_shipped_model(synth_root, capsys):
    assert main(["localize", "--data", str(synth_root), "--sample", "0"]) == 0
    assert "camera BEV + exhaustive search" in capsys.readouterr().out
