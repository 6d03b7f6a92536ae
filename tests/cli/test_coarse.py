"""``holo fit-coarse``: class models fitted to a checkpoint's own BEV, written into a usable checkpoint."""

import json

import torch
from omegaconf import OmegaConf

from holo.cli.main import main


def test_fit_coarse_writes_per_ring_models_that_eval_uses(camera_checkpoint, tmp_path, capsys):
    ckpt, _ = camera_checkpoint
    out = tmp_path / "coarse.ckpt"
    assert (
        main(
            [
                "fit-coarse",
                "--checkpoint",
                str(ckpt),
                "--samples",
                "4",
                "--refine-iterations",
                "0",
                "--out",
                str(out),
            ]
        )
        == 0
    )
    captured = capsys.readouterr()
    assert "fitted on 4 samples of split 'train'" in captured.err and f"wrote {out}" in captured.err
    coarse = OmegaConf.create(torch.load(out, weights_only=False)["hyper_parameters"]["cfg"]).model.coarse
    assert coarse.enabled and coarse.refine_iterations == 0 and list(coarse.rings_m) == [10.0, 20.0]
    for cls in (coarse.road, coarse.building):
        assert len(cls.probs) == len(cls.marginal) == 3
        assert all(len(row) == len(cls.bands_m) + 1 and all(0 < p < 1 for p in row) for row in cls.probs)

    report = tmp_path / "eval.json"
    assert main(["eval", "--checkpoint", str(out), "--limit", "2", "--json", str(report)]) == 0
    assert "coarse" in json.loads(report.read_text())

    one = tmp_path / "one.ckpt"
    assert (
        main(
            [
                "fit-coarse",
                "--checkpoint",
                str(ckpt),
                "--samples",
                "2",
                "--rings-m",
                "none",
                "--out",
                str(one),
            ]
        )
        == 0
    )
    coarse = OmegaConf.create(torch.load(one, weights_only=False)["hyper_parameters"]["cfg"]).model.coarse
    assert list(coarse.rings_m) == [] and isinstance(coarse.road.marginal, float)
    capsys.readouterr()
    assert main(["fit-coarse", "--checkpoint", str(ckpt), "--rings-m", "20,10"]) != 0
    assert "rings_m must be increasing" in capsys.readouterr().err
