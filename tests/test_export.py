import numpy as np
import pytest
import torch

from holo.cli.main import main
from holo.errors import InputError
from holo.export import export_model, onnx_parity
from holo.models import build_model
from holo.train.evaluate import load_checkpoint

pytest.importorskip("onnxruntime")


def test_export_cli_and_parity(oracle_checkpoint, tmp_path, capsys):
    ckpt, cfg = oracle_checkpoint
    out = tmp_path / "oracle.onnx"
    assert main(["export", "--checkpoint", str(ckpt), "--onnx", str(out)]) == 0
    assert out.stat().st_size > 10_000
    assert "whole network" in capsys.readouterr().err
    module, _ = load_checkpoint(ckpt)
    diff = onnx_parity(module.model, cfg, out, batch=3)  # another batch size than exported: dynamic axis
    assert diff["position_m"] < 1e-3 and diff["yaw_deg"] < 1e-3 and diff["corners_px"] < 1e-2


@pytest.mark.parametrize("search", [False, True], ids=["holo", "search"])
def test_camera_model_runs_in_onnxruntime_as_a_localizer(camera_checkpoint, synth_root, tmp_path, search):
    """The whole camera network (HOLO), or its BEV network with the exhaustive search after it (the
    shipped kind), through ``Localizer.from_onnx``: the same world poses as the torch Localizer."""
    from holo import Localizer
    from holo.data.datamodule import build_dataset
    from holo.inference.checkpoint import checkpoint_config
    from holo.osm import read_osm, resolve_origin
    from test_api import _inputs

    ckpt, cfg = camera_checkpoint
    cfg = checkpoint_config(ckpt)
    if search:
        cfg.model.coarse.enabled, cfg.model.coarse.refine_iterations = True, 0
    torch.manual_seed(0)
    model = build_model(cfg).eval()
    path = export_model(model, cfg, tmp_path / "camera.onnx")
    assert model.graph_kind() == ("bev" if search else "poses")
    torch_loc, onnx_loc = Localizer(model, cfg), Localizer.from_onnx(path)
    ds = build_dataset(cfg, "val", train=False)
    imgs, k, r, t = _inputs(ds, 0)
    lm = ds.adapter.location_maps(ds.frames[0].location, with_hd=False)
    sd = read_osm(lm.osm_path, resolve_origin(lm.origin, lm.offset_m), progress=False)
    prior = ds[0]["pose_prior"].numpy()
    a = torch_loc.localize(imgs, k, r, t, prior, sd)
    b = onnx_loc.localize(imgs, k, r, t, prior, sd)
    assert np.abs(a.pose[:, :2] - b.pose[:, :2]).max() < 1e-3
    assert np.degrees(np.abs(a.pose[:, 2] - b.pose[:, 2])).max() < 1e-3
    assert a.per_iteration.shape == b.per_iteration.shape
    np.testing.assert_allclose(a.confidence, b.confidence, atol=1e-3)
    if not search:
        assert a.position_std_m is None and b.position_std_m is None
        return
    # The search's spread, and a drive fused over keyframes, come out of ONNX as out of torch.
    np.testing.assert_allclose(a.position_std_m, b.position_std_m, atol=1e-2)
    runs = [torch_loc.sequence(frames=2), onnx_loc.sequence(frames=2)]
    for i in range(3):
        imgs, k, r, t = _inputs(ds, i)
        prior, odo = ds[i]["pose_prior"].numpy(), np.asarray(ds.frames[i].ego_pose)
        a, b = (s.localize(ds.frames[i].scene, imgs, k, r, t, prior, odo, sd) for s in runs)
        assert np.abs(a.pose[:, :2] - b.pose[:, :2]).max() < 1e-2
        assert np.degrees(np.abs(a.pose[:, 2] - b.pose[:, 2])).max() < 1e-2
        np.testing.assert_allclose(a.position_std_m, b.position_std_m, atol=1e-2)


def test_export_refuses_bad_input(oracle_checkpoint, tmp_path):
    ckpt, cfg = oracle_checkpoint
    module, _ = load_checkpoint(ckpt)
    with pytest.raises(InputError, match=r"\.onnx"):
        export_model(module.model, cfg, tmp_path / "x.txt")
    from holo.inference.onnx import OnnxModel

    with pytest.raises(InputError, match="does not exist"):
        OnnxModel(tmp_path / "none.onnx")
    (tmp_path / "bad.onnx").write_bytes(b"not onnx")
    with pytest.raises(InputError, match="cannot load ONNX model"):
        OnnxModel(tmp_path / "bad.onnx")


def test_missing_and_foreign_checkpoints(tmp_path):
    with pytest.raises(InputError, match="does not exist"):
        load_checkpoint(tmp_path / "none.ckpt")
    bad = tmp_path / "bad.ckpt"
    bad.write_bytes(b"not a checkpoint")
    with pytest.raises(InputError, match="not a holo checkpoint"):
        load_checkpoint(bad)


def test_a_checkpoint_with_a_nan_weight_is_refused_by_name(oracle_checkpoint, tmp_path, capsys):
    ckpt, _ = oracle_checkpoint
    saved = torch.load(ckpt, weights_only=False)
    name = next(k for k, v in saved["state_dict"].items() if v.is_floating_point() and "estimator" in k)
    saved["state_dict"][name][..., 0] = float("nan")
    torch.save(saved, tmp_path / "nan.ckpt")
    with pytest.raises(InputError, match=rf"weight {name[len('model.') :]} holds NaN"):
        load_checkpoint(tmp_path / "nan.ckpt")
    assert main(["eval", "--checkpoint", str(tmp_path / "nan.ckpt")]) == 1
    assert "holds NaN or infinite values" in capsys.readouterr().err


def test_a_checkpoint_lacking_a_weight_or_holding_a_foreign_one_names_it(oracle_checkpoint, tmp_path):
    ckpt, _ = oracle_checkpoint
    saved = torch.load(ckpt, weights_only=False)
    gone = next(k for k in saved["state_dict"] if k.startswith("model.estimator"))
    lacking = {**saved, "state_dict": {k: v for k, v in saved["state_dict"].items() if k != gone}}
    torch.save(lacking, tmp_path / "lacking.ckpt")
    with pytest.raises(InputError, match=rf"lacks 1 weight\(s\) of this model, e.g. {gone[len('model.') :]}"):
        load_checkpoint(tmp_path / "lacking.ckpt")
    extra = {**saved, "state_dict": {**saved["state_dict"], "model.estimator.stray": torch.zeros(2)}}
    torch.save(extra, tmp_path / "extra.ckpt")
    with pytest.raises(
        InputError, match=r"holds 1 weight\(s\) this model has no place for, e.g. estimator.stray"
    ):
        load_checkpoint(tmp_path / "extra.ckpt")


def test_checkpoint_from_another_config_names_the_keys(oracle_checkpoint):
    ckpt, cfg = oracle_checkpoint
    cfg.model.estimator.iterations = 2
    with pytest.raises(InputError, match=r"model\.estimator\.iterations \(checkpoint 6, config 2\)"):
        load_checkpoint(ckpt, cfg)


def test_slim_checkpoint_loads_with_the_same_outputs(oracle_checkpoint, tmp_path):
    from holo.bench import synthetic_batch

    ckpt, cfg = oracle_checkpoint
    slim = tmp_path / "slim.ckpt"
    assert main(["export", "--checkpoint", str(ckpt), "--weights", str(slim)]) == 0
    assert slim.stat().st_size < 0.6 * ckpt.stat().st_size
    a, _ = load_checkpoint(ckpt)
    b, _ = load_checkpoint(slim)
    batch = synthetic_batch(cfg, torch.device("cpu"))
    with torch.inference_mode():
        ca = a.model(batch)["corners"][-1]
        cb = b.model(batch)["corners"][-1]
    assert (ca - cb).abs().max() < 0.5  # float16 weights: corners within half a map pixel
    assert main(["export", "--checkpoint", str(ckpt)]) == 1


def test_a_long_config_difference_names_the_model_first_and_counts_the_rest(oracle_checkpoint):
    from omegaconf import OmegaConf

    from holo.config import load_config

    ckpt, _ = oracle_checkpoint
    other = load_config("configs/orienternet_synth_oracle.yaml")  # another model: many keys differ
    for i, key in enumerate(("match_dim", "temperature", "yaw_step_deg", "yaw_chunk")):
        OmegaConf.update(other, f"model.orienternet.{key}", 3 + i)
    for i, key in enumerate(("patch", "embed_dim", "token_dim", "layers")):
        OmegaConf.update(other, f"model.ca.{key}", 8 + i)
    with pytest.raises(
        InputError,
        match=r"another config: model\.name \(checkpoint 'holo', config 'orienternet'\), .*, and \d+ more$",
    ):
        load_checkpoint(ckpt, other)
