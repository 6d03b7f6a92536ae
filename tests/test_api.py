import cv2
import numpy as np
import pytest
import torch

from holo import Localizer
from holo.data.datamodule import build_dataset
from holo.data.dataset import collate
from holo.errors import InputError
from holo.inference import world_poses
from holo.osm import read_osm, resolve_origin


@pytest.fixture(scope="module")
def setup(camera_checkpoint):
    ckpt, cfg = camera_checkpoint
    loc = Localizer.from_checkpoint(ckpt)
    ds = build_dataset(cfg, "val", train=False)
    return loc, ds


def _inputs(ds, i):
    f = ds.frames[i]
    imgs = [cv2.cvtColor(cv2.imread(str(c.image_path)), cv2.COLOR_BGR2RGB) for c in f.cameras]
    k = np.stack([c.intrinsics for c in f.cameras])
    r = np.stack([c.sensor2ego_rot for c in f.cameras])
    t = np.stack([c.sensor2ego_trans for c in f.cameras])
    return imgs, k, r, t


def test_localizer_matches_the_evaluation_pipeline(setup):
    loc, ds = setup
    sample = ds[0]
    imgs, k, r, t = _inputs(ds, 0)
    lm = ds.adapter.location_maps(ds.frames[0].location, with_hd=False)
    # The SD map aligned as the dataset aligns it (its recorded drift corrected through offset_m).
    sd = read_osm(lm.osm_path, resolve_origin(lm.origin, lm.offset_m), progress=False)
    seen = []
    hook = loc.model.register_forward_pre_hook(lambda _, args: seen.append(args[0]))
    res = loc.localize(imgs, k, r, t, sample["pose_prior"].numpy(), sd)
    hook.remove()
    # The model sees the prior's world pose, which orients an exhaustive search's box support.
    torch.testing.assert_close(seen[0]["pose_prior"], sample["pose_prior"][None])
    assert res.pose.shape == (1, 3) and np.isfinite(res.pose).all()
    assert res.per_iteration.shape == (1, 6, 3) and res.homography.shape == (1, 3, 3)
    assert 0 < res.confidence[0] <= 1
    assert res.position_std_m is None  # HOLO's iterations pick no candidate of a pose volume
    with torch.inference_mode():
        batch = collate([sample])
        out = loc.model(batch)
    ref = world_poses(batch["pose_prior"], out["pose_tile"][-1]).numpy()
    np.testing.assert_allclose(res.pose, ref, atol=1e-3)
    # Latitude and longitude: back through the map's alignment to the metres, and (independently) the
    # haversine distance from the origin is the distance in the map's tangent plane (to 0.5 %).
    alignment = sd.alignment
    lat, lon = res.lat_lon[0]
    np.testing.assert_allclose(alignment.project(lon, lat), res.pose[0, :2], atol=1e-3)
    p1, p2, dl = (
        np.radians(alignment.lat0),
        np.radians(lat - alignment.drift_deg[0]),
        np.radians(lon - alignment.drift_deg[1] - alignment.lon0),
    )
    a = np.sin((p2 - p1) / 2) ** 2 + np.cos(p1) * np.cos(p2) * np.sin(dl / 2) ** 2
    metres = 2 * 6371008.8 * np.arcsin(np.sqrt(a))
    plane = np.hypot(*(res.pose[0, :2] - np.asarray(alignment.offset_m)))
    assert abs(metres - plane) < 5e-3 * plane + 0.5  # a sphere against the WGS84 ellipsoid
    # Batched: two rigs at once give the same answers as one at a time.
    imgs1, k1, r1, t1 = _inputs(ds, 1)
    two = loc.localize(
        [imgs, imgs1],
        np.stack([k, k1]),
        np.stack([r, r1]),
        np.stack([t, t1]),
        np.stack([sample["pose_prior"].numpy(), ds[1]["pose_prior"].numpy()]),
        sd,
    )
    np.testing.assert_allclose(two.pose[0], res.pose[0], atol=1e-3)


def test_localizer_bad_input(setup):
    loc, ds = setup
    imgs, k, r, t = _inputs(ds, 0)
    lm = ds.adapter.location_maps(ds.frames[0].location, with_hd=False)
    prior = ds[0]["pose_prior"].numpy()
    with pytest.raises(InputError, match="expected 6 camera images"):
        loc.localize(imgs[:5], k, r, t, prior, lm.osm_path, lm.origin)
    with pytest.raises(InputError, match=r"intrinsics must be \[6, 3, 3\]"):
        loc.localize(imgs, k[:5], r, t, prior, lm.osm_path, lm.origin)
    with pytest.raises(InputError, match="outside the OSM map"):
        loc.localize(imgs, k, r, t, prior + np.array([50_000.0, 0, 0]), lm.osm_path, lm.origin)
    with pytest.raises(InputError, match="uint8"):
        loc.localize([i.astype(np.float32) for i in imgs], k, r, t, prior, lm.osm_path, lm.origin)
    with pytest.raises(InputError, match="origin"):
        loc.localize(imgs, k, r, t, prior, lm.osm_path)  # a file needs an origin to be aligned
    with pytest.raises(InputError, match="prior uncertainty per query needs"):  # HOLO's iterations
        loc.localize(imgs, k, r, t, prior, lm.osm_path, lm.origin, prior_noise=(5.0, 5.0))


def test_localizer_refuses_calibration_and_priors_that_give_wrong_poses(setup):
    loc, ds = setup
    imgs, k, r, t = _inputs(ds, 0)
    lm = ds.adapter.location_maps(ds.frames[0].location, with_hd=False)
    prior = ds[0]["pose_prior"].numpy()

    def refused(match, imgs=imgs, k=k, r=r, t=t, prior=prior):
        with pytest.raises(InputError, match=match):
            loc.localize(imgs, k, r, t, prior, lm.osm_path, lm.origin)

    refused(r"prior must be finite", prior=prior * np.array([np.nan, 1, 1]))
    nan_k = k.copy()
    nan_k[2, 0, 2] = np.nan
    refused(r"calibration: intrinsics has NaN", k=nan_k)
    refused(r"positive focal lengths", k=np.zeros_like(k))
    refused(r"sensor2ego_rot is not a rotation", r=r * 1.1)
    mirrored = r.copy()
    mirrored[:, :, 0] *= -1  # orthonormal but det -1
    refused(r"not a rotation .*det = -1", r=mirrored)
    refused(r"sensor2ego_trans has NaN", t=t * np.nan)
    refused(
        r"images must be non-empty HxWx3 uint8 RGB arrays, got \(\d+, \d+\)", imgs=[i[..., 0] for i in imgs]
    )
    refused(r"images must be non-empty .* got \(0, 0, 3\)", imgs=[np.zeros((0, 0, 3), np.uint8)] * len(imgs))
    refused(r"prior must be numbers of shape \[3\], got str", prior="north of the station")


def test_a_bad_device_name_is_named_not_the_checkpoint(oracle_checkpoint):
    with pytest.raises(InputError, match="device 'gpu0' is not a device name"):
        Localizer.from_checkpoint(oracle_checkpoint[0], device="gpu0")


def test_inference_needs_no_lightning(oracle_checkpoint):
    """The API loads and runs a checkpoint through holo.inference: no training code is imported."""
    import subprocess
    import sys

    code = (
        "import sys; from holo import Localizer\n"
        f"Localizer.from_checkpoint({str(oracle_checkpoint[0])!r})\n"
        "print(sorted(m for m in ('lightning', 'holo.train') if m in sys.modules))\n"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "[]"


def test_sequence_localizer_matches_the_sequence_evaluation(synth_root, tmp_path):
    """``Localizer.sequence`` fuses a drive keyframe by keyframe exactly as ``holo eval --sequence``."""
    from omegaconf import OmegaConf

    from holo.train.evaluate import evaluate
    from holo_testing import save_checkpoint, synth_config

    cfg = synth_config(synth_root)
    OmegaConf.update(cfg, "model.coarse", {"enabled": True, "refine_iterations": 0}, merge=True)
    ckpt = save_checkpoint(cfg, tmp_path / "search.ckpt")
    loc = Localizer.from_checkpoint(ckpt)
    ds = build_dataset(cfg, "val", train=False)
    lm = ds.adapter.location_maps(ds.frames[0].location, with_hd=False)
    sd = read_osm(lm.osm_path, resolve_origin(lm.origin, lm.offset_m), progress=False)
    seq, n = loc.sequence(frames=2), 4
    errors = []
    for i in range(n):
        imgs, k, r, t = _inputs(ds, i)
        prior, gt = ds[i]["pose_prior"].numpy(), np.asarray(ds.frames[i].ego_pose)
        res = seq.localize(ds.frames[i].scene, imgs, k, r, t, prior, gt, sd)
        assert res.pose.shape == (1, 3) and 0 < res.confidence[0] <= 1
        assert res.position_std_m.shape == (1, 2) and (res.position_std_m >= 0).all()
        if i == 0:  # no past yet: the keyframe's own search
            np.testing.assert_allclose(res.pose, loc.localize(imgs, k, r, t, prior, sd).pose, atol=1e-6)
        errors.append(np.hypot(*(res.pose[0, :2] - gt[:2])))
    OmegaConf.update(cfg, "sequence.frames", 2)
    report = evaluate(cfg, ckpt, limit=n)
    np.testing.assert_allclose(errors, report["samples"]["position_m"], atol=1e-3)
    # Offline smoothing: each keyframe also fused with the next one, returned once that one is pushed.
    smooth, done = loc.sequence(frames=2, future=1), []
    for i in range(n):
        imgs, k, r, t = _inputs(ds, i)
        prior, gt = ds[i]["pose_prior"].numpy(), np.asarray(ds.frames[i].ego_pose)
        ready = smooth.push(i, ds.frames[i].scene, imgs, k, r, t, prior, gt, sd)
        assert [key for key, _ in ready] == ([i - 1] if i else [])
        done += ready
    with pytest.raises(InputError, match="already pending"):
        smooth.push(n - 1, ds.frames[0].scene, imgs, k, r, t, prior, gt, sd)
    last = smooth.flush()
    assert [key for key, _ in last] == [n - 1] and smooth.flush() == []
    smoothed = [np.hypot(*(res.pose[0, :2] - ds.frames[key].ego_pose[:2])) for key, res in done + last]
    OmegaConf.update(cfg, "sequence.future", 1)
    report = evaluate(cfg, ckpt, limit=n)
    np.testing.assert_allclose(smoothed, report["samples"]["position_m"], atol=1e-3)
    np.testing.assert_allclose(smoothed[-1], errors[-1], atol=1e-6)  # the last has no next keyframe
    with pytest.raises(InputError, match="use push/flush"):
        smooth.localize("d", imgs, k, r, t, prior, gt, sd)
    with pytest.raises(InputError, match="odometry must be finite"):
        seq.localize("d", imgs, k, r, t, prior, gt * np.array([1.0, np.nan, 1.0]), sd)
    with pytest.raises(InputError, match="one rig at a time"):
        seq.localize(
            "d",
            [imgs, imgs],
            np.stack([k, k]),
            np.stack([r, r]),
            np.stack([t, t]),
            np.stack([prior, prior]),
            np.stack([gt, gt]),
            sd,
        )
    with pytest.raises(InputError, match="exhaustive search"):
        setup_loc = Localizer.from_checkpoint(tmp_path / "search.ckpt")
        setup_loc.model.coarse = None
        setup_loc.sequence()


def test_a_searching_model_reports_the_searchs_confidence(synth_root, tmp_path):
    """The search as the final stage (no HOLO iteration after it): the API's confidence is the search
    margin's, as holo eval reads it, and finite (iterates alone would give NaN for one estimate)."""
    from omegaconf import OmegaConf

    from holo.models.template import margin_confidence
    from holo_testing import save_checkpoint, synth_config

    cfg = synth_config(synth_root)
    OmegaConf.update(cfg, "model.coarse.enabled", True)
    OmegaConf.update(cfg, "model.coarse.refine_iterations", 0)
    loc = Localizer.from_checkpoint(save_checkpoint(cfg, tmp_path / "search.ckpt"))
    ds = build_dataset(cfg, "val", train=False)
    sample = ds[0]
    imgs, k, r, t = _inputs(ds, 0)
    lm = ds.adapter.location_maps(ds.frames[0].location, with_hd=False)
    sd = read_osm(lm.osm_path, resolve_origin(lm.origin, lm.offset_m), progress=False)
    res = loc.localize(imgs, k, r, t, sample["pose_prior"].numpy(), sd)
    with torch.inference_mode():
        out = loc.model(collate([sample]))
    assert res.per_iteration.shape == (1, 1, 3)
    assert np.isfinite(res.confidence).all() and 0 <= res.confidence[0] <= 1
    np.testing.assert_allclose(res.confidence, margin_confidence(out["search_margin"]).numpy(), rtol=1e-5)
    # A prior uncertainty per query: the model's own range changes nothing; a smaller one keeps the
    # estimate inside it (plus the search's margins), from the same search.
    prior = sample["pose_prior"].numpy()
    same = loc.localize(imgs, k, r, t, prior, sd, prior_noise=(cfg.data.noise_m, cfg.data.noise_deg))
    np.testing.assert_allclose(same.pose, res.pose, atol=1e-6)
    near = loc.localize(imgs, k, r, t, prior, sd, prior_noise=(2.0, 2.0))
    margin = loc.cfg.model.coarse
    d = near.pose[0, :2] - prior[:2]
    assert np.abs(d).max() <= 2.0 + margin.translation_margin_m + 1.0  # + sub-pixel refinement
    yaw = np.degrees(np.angle(np.exp(1j * (near.pose[0, 2] - prior[2]))))
    assert abs(yaw) <= 2.0 + margin.yaw_margin_deg + margin.yaw_step_deg
    with pytest.raises(InputError, match=r"within the model's search range of 30 m \(data.noise_m\)"):
        loc.localize(imgs, k, r, t, prior, sd, prior_noise=(31.0, 2.0))
    with pytest.raises(InputError, match="prior_noise"):
        loc.localize(imgs, k, r, t, prior, sd, prior_noise=(5.0, 5.0, 1.0))


def test_every_entry_point_gives_one_keyframe_the_same_pose_confidence_and_spread(
    synth_root, tmp_path, capsys
):
    """The API, holo eval, holo localize, the ONNX backend and the fusion all go through
    ``holo.inference.Predictor``: the same numbers for the same input, the spread's systematic floor
    included."""
    import json
    import re

    from omegaconf import OmegaConf

    from holo.cli.main import main
    from holo_testing import save_checkpoint, synth_config

    cfg = synth_config(synth_root)
    OmegaConf.update(cfg, "model.coarse", {"enabled": True, "refine_iterations": 0}, merge=True)
    OmegaConf.update(cfg, "sequence.spread_floor_m", [0.7, 0.2])
    ckpt = save_checkpoint(cfg, tmp_path / "search.ckpt")
    loc = Localizer.from_checkpoint(ckpt)
    ds = build_dataset(cfg, "val", train=False)
    lm = ds.adapter.location_maps(ds.frames[0].location, with_hd=False)
    sd = read_osm(lm.osm_path, resolve_origin(lm.origin, lm.offset_m), progress=False)
    imgs, k, r, t = _inputs(ds, 0)
    res = loc.localize(imgs, k, r, t, ds[0]["pose_prior"].numpy(), sd)
    assert (res.position_std_m >= [0.7, 0.2]).all()  # never below the floor
    out = tmp_path / "eval.json"
    assert main(["eval", "--checkpoint", str(ckpt), "--limit", "1", "--json", str(out)]) == 0
    samples = json.loads(out.read_text())["samples"]
    gt = np.asarray(ds.frames[0].ego_pose)
    assert np.hypot(*(res.pose[0, :2] - gt[:2])) == pytest.approx(samples["position_m"][0], abs=1e-3)
    np.testing.assert_allclose(res.position_std_m[0], samples["position_std_m"][0], atol=1e-4)
    assert res.confidence[0] == pytest.approx(samples["confidence"][0], abs=1e-5)
    assert 0 < res.confidence[0] <= 1
    # holo localize prints the same estimate, confidence and spread.
    ds_cfg = ["--data", str(synth_root)]
    capsys.readouterr()
    assert main(["localize", "--checkpoint", str(ckpt), *ds_cfg, "--split", "val", "--sample", "0"]) == 0
    printed = capsys.readouterr().out
    x, y = (float(v) for v in re.search(r"estimate +x (-?[\d.]+) m, y (-?[\d.]+) m", printed).groups())
    np.testing.assert_allclose([x, y], res.pose[0, :2], atol=0.006)
    assert f"confidence {res.confidence[0]:.2f}" in printed
    assert f"{res.position_std_m[0, 0]:.2f} / {res.position_std_m[0, 1]:.2f} m" in printed
    # The ONNX backend, and the fusion on a drive's first keyframe (nothing before it to fuse).
    from holo.export import export_model

    onnx = Localizer.from_onnx(export_model(loc.model, loc.cfg, tmp_path / "search.onnx"))
    for other in (
        onnx.localize(imgs, k, r, t, ds[0]["pose_prior"].numpy(), sd),
        loc.sequence(frames=4).localize("d", imgs, k, r, t, ds[0]["pose_prior"].numpy(), gt, sd),
    ):
        np.testing.assert_allclose(other.pose, res.pose, atol=1e-2)
        assert 0 < other.confidence[0] <= 1 and np.isfinite(other.position_std_m).all()
