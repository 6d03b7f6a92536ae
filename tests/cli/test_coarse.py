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
                "sequence.spread_floor_m=[1.5,0.25]",
            ]
        )
        == 0
    )
    captured = capsys.readouterr()
    assert "fitted on 4 samples of split 'train'" in captured.err and f"wrote {out}" in captured.err
    saved = OmegaConf.create(torch.load(out, weights_only=False)["hyper_parameters"]["cfg"])
    assert list(saved.sequence.spread_floor_m) == [1.5, 0.25]  # the overrides travel with the fit
    coarse = saved.model.coarse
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


def test_fit_coarse_fits_every_map_class_of_a_search_config_and_writes_a_config_eval_reads(
    synth_root, tmp_path, capsys
):
    from holo.config import load_config
    from holo_testing import synth_config

    base = tmp_path / "search.yaml"
    cfg = synth_config(synth_root)
    base.write_text(OmegaConf.to_yaml(cfg))
    out = tmp_path / "fitted.yaml"
    args = ["fit-coarse", "--config", str(base), "--samples", "4", "--rings-m", "none", "--out", str(out)]
    overrides = ["model.name=template", "model.bev_input=oracle", "map.classes=[road,building,tree,pole]"]
    assert main([*args, *overrides]) == 0
    printed = OmegaConf.create(capsys.readouterr().out).model.template
    fitted = load_config(out)
    assert list(fitted.map.classes) == ["road", "building", "tree", "pole"]
    for name in ("road", "building", "tree", "pole"):
        assert fitted.model.template[name] == printed[name]
        assert len(printed[name].probs) == len(printed[name].bands_m) + 1
    # Trees are found near the map's trees: the nearest band is likelier than the marginal.
    assert printed.tree.probs[0] > 5 * printed.tree.marginal
    report = tmp_path / "eval.json"
    assert main(["eval", str(out), "--limit", "2", "--json", str(report)]) == 0
    iou = json.loads(report.read_text())["iou"]
    assert {f"bev_{c}" for c in ("road", "building", "tree", "pole")} <= set(iou)
    assert main(["fit-coarse", "--config", str(base), "--samples", "2"]) == 1
    assert "needs model.name=template" in capsys.readouterr().err
