"""The data layer on a tiny synthetic nuScenes-format dataset generated for the test session."""

import math
import shutil

import cv2
import numpy as np
import pytest
import torch
from pyquaternion import Quaternion
from torch.utils.data import DataLoader

from holo.config import grids
from holo.data.batch import INPUT_KEYS, TARGET_KEYS, check_batch
from holo.data.datamodule import build_dataset
from holo.data.dataset import collate
from holo.errors import InputError
from holo.synth.world import CLASSES
from holo.viz.common import denormalize
from holo_testing import synth_config


@pytest.fixture(scope="module")
def val_set(synth_root):
    return build_dataset(synth_config(synth_root), "val", train=False)


def test_shapes_and_dtypes(val_set, synth_root):
    cfg = synth_config(synth_root)
    bev, tile = grids(cfg)
    s = val_set[0]
    h, w = cfg.data.image_size
    assert s["images"].shape == (6, 3, h, w) and s["images"].dtype == torch.float32
    assert (
        s["intrinsics"].shape == (6, 3, 3)
        and s["post_rot"].shape == (6, 3, 3)
        and s["post_trans"].shape == (6, 3)
    )
    assert s["map"].shape == (2, tile.height, tile.width) and s["map_target"].shape == s["map"].shape
    assert s["bev_target"].shape == (2, bev.height, bev.width)
    assert set(torch.unique(s["map"]).tolist()) <= {0.0, 1.0}
    assert (
        s["pose_gt"].dtype == torch.float64 and s["H_gt"].shape == (3, 3) and s["corners_gt"].shape == (4, 2)
    )
    sizes = check_batch(collate([s, val_set[1]]), (*INPUT_KEYS, *TARGET_KEYS), H=h, W=w, Hb=bev.height)
    assert sizes["B"] == 2 and sizes["N"] == 6 and (sizes["Hm"], sizes["Wm"]) == (tile.height, tile.width)
    train = build_dataset(cfg, "train", train=True)
    assert train[0]["images"].shape[0] == 5  # a random 5 of the 6 cameras in training


def test_gt_in_tile_frame_matches_the_devkit(val_set, synth_root):
    from nuscenes.nuscenes import NuScenes

    nusc = NuScenes("v1.0-holo", str(synth_root), verbose=False)
    for i in (0, len(val_set) - 1):
        s = val_set[i]
        sd = nusc.get("sample_data", nusc.get("sample", s["token"])["data"]["CAM_FRONT"])
        ep = nusc.get("ego_pose", sd["ego_pose_token"])
        yaw = Quaternion(ep["rotation"]).yaw_pitch_roll[0]
        px, py, pyaw = s["pose_prior"].tolist()
        dx, dy = ep["translation"][0] - px, ep["translation"][1] - py
        expected = [
            math.cos(pyaw) * dx + math.sin(pyaw) * dy,
            -math.sin(pyaw) * dx + math.cos(pyaw) * dy,
            math.remainder(yaw - pyaw, 2 * math.pi),
        ]
        np.testing.assert_allclose(s["pose_gt_tile"].double().numpy(), expected, atol=1e-4)
        d = np.hypot(*(np.array(s["pose_prior"][:2]) - np.array(ep["translation"][:2])))
        assert d <= 30 * math.sqrt(2) + 1e-6


@pytest.mark.parametrize("bev_target", ["hd_drivable", "osm_road"])
def test_bev_road_target_under_the_ego(synth_root, bev_target):
    ds = build_dataset(synth_config(synth_root, bev_target=bev_target), "val", train=False)
    hits = []
    for i in range(0, len(ds), 3):
        t = ds[i]["bev_target"][0]
        h, w = t.shape
        hits.append(t[h // 2 - 2 : h // 2 + 2, w // 2 - 2 : w // 2 + 2].max().item())
    assert np.mean(hits) >= 0.9


def test_validation_priors_fixed_across_loads_and_workers(synth_root, val_set):
    other = build_dataset(synth_config(synth_root), "val", train=False)
    a = torch.stack([val_set[i]["pose_prior"] for i in range(len(val_set))])
    b = torch.stack([other[i]["pose_prior"] for i in range(len(other))])
    assert torch.equal(a, b)
    loader = DataLoader(other, batch_size=3, num_workers=2, collate_fn=collate)
    c = torch.cat([batch["pose_prior"] for batch in loader])
    assert torch.equal(a, c)
    train = build_dataset(synth_config(synth_root), "val", train=True)
    assert not torch.equal(train[0]["pose_prior"], a[0])  # training draws its own noise


def test_scene_scope_priors_share_one_error_per_drive(synth_root, val_set):
    """data.prior_scope=scene: every keyframe of a drive has the same world offset and yaw offset (a
    GPS bias); drives differ; the default draws a new error per keyframe."""

    def errors(ds):
        out = {}
        for i in range(len(ds)):
            s = ds[i]
            err = (s["pose_prior"] - s["pose_gt"]).numpy()
            err[2] = math.remainder(err[2], 2 * math.pi)
            out.setdefault(ds.frames[i].scene, []).append(err)
        return {k: np.array(v) for k, v in out.items()}

    scoped = errors(build_dataset(synth_config(synth_root, prior_scope="scene"), "val", train=False))
    for errs in scoped.values():
        assert len(errs) > 1 and np.allclose(errs, errs[0], atol=1e-9)
        assert np.abs(errs[0][:2]).max() <= 30.0
    if len(scoped) > 1:
        firsts = [e[0] for e in scoped.values()]
        assert not np.allclose(firsts[0], firsts[1])
    per_sample = errors(val_set)
    assert not all(np.allclose(e, e[0]) for e in per_sample.values())
    with pytest.raises(InputError, match=r"data\.prior_scope"):
        build_dataset(synth_config(synth_root, prior_scope="drive"), "val", train=False)


def _project(points_ego, cam_rot, cam_trans, k):
    pc = (points_ego - cam_trans) @ cam_rot  # ego -> camera: R^T (p - t)
    uvw = pc @ k.T
    return uvw[:, :2] / uvw[:, 2:], pc[:, 2]


def test_augmentation_is_consistent_with_the_projection(synth_root):
    """Road points projected with the devkit calibration and post_rot/post_trans land on road pixels
    of the semantic sidecar, and the augmented image shows there what the original image shows."""
    from nuscenes.nuscenes import NuScenes

    cfg = synth_config(synth_root)
    ds = build_dataset(cfg, "train", train=True)
    nusc = NuScenes("v1.0-holo", str(synth_root), verbose=False)
    road_ids = {CLASSES["road"], CLASSES["lane_marking"]}
    on_road, colour_err = [], []
    rng = np.random.default_rng(0)
    for index in range(0, len(ds), 4):
        s = ds[index]
        frame = ds.frames[index]
        # Ground points around the ego, on the road centre line under it.
        pts = np.c_[rng.uniform(-6, 6, 200), rng.uniform(-1.0, 1.0, 200), np.zeros(200)]
        for ci in range(s["images"].shape[0]):
            # Which of the frame's cameras this is (training keeps a random 5 of 6).
            cam = next(
                c
                for c in frame.cameras
                if np.allclose(c.sensor2ego_trans, s["sensor2ego_trans"][ci], atol=1e-5)
            )
            name = cam.name
            uv, depth = _project(pts, cam.sensor2ego_rot, cam.sensor2ego_trans, cam.intrinsics)
            sd_token = nusc.get("sample", frame.token)["data"][name]
            sem = cv2.imread(
                str(synth_root / "holo" / "semantic" / name / f"{sd_token}.png"), cv2.IMREAD_UNCHANGED
            )
            orig = cv2.cvtColor(cv2.imread(str(cam.image_path)), cv2.COLOR_BGR2RGB).astype(float) / 255
            aug = denormalize(s["images"][ci])
            uv_aug = (
                uv @ s["post_rot"][ci, :2, :2].double().numpy().T + s["post_trans"][ci, :2].double().numpy()
            )
            h, w = sem.shape[:2]
            ha, wa = aug.shape[:2]
            ok = (depth > 1) & (uv[:, 0] > 2) & (uv[:, 0] < w - 2) & (uv[:, 1] > 2) & (uv[:, 1] < h - 2)
            ok &= (uv_aug[:, 0] > 2) & (uv_aug[:, 0] < wa - 2) & (uv_aug[:, 1] > 2) & (uv_aug[:, 1] < ha - 2)
            for (u, v), (ua, va) in zip(uv[ok], uv_aug[ok], strict=True):
                label = sem[int(v), int(u)]
                if label == CLASSES["car"]:
                    continue  # traffic may stand on the road
                on_road.append(label in road_ids)
                colour_err.append(np.abs(aug[int(va), int(ua)] - orig[int(v), int(u)]).mean())
    assert len(on_road) > 50
    assert np.mean(on_road) >= 0.9
    assert np.median(colour_err) < 0.08


def test_bad_input(synth_root, tmp_path):
    with pytest.raises(InputError, match="unknown split 'tset'"):
        build_dataset(synth_config(synth_root), "tset", train=False)
    broken = tmp_path / "broken"
    shutil.copytree(synth_root, broken, ignore=shutil.ignore_patterns("cache"))
    ds = build_dataset(synth_config(broken), "val", train=False)
    victim = ds.frames[1].cameras[2].image_path
    victim.write_bytes(b"not a jpeg")
    with pytest.raises(InputError, match=str(victim.name)):
        ds[1]
    skipping = build_dataset(synth_config(broken, on_error="skip"), "val", train=False)
    batch = collate([skipping[0], skipping[1], skipping[2]])
    assert batch["n_skipped"] == 1 and batch["pose_gt"].shape[0] == 2
    assert batch["skipped"] == [ds.frames[1].token]
    assert collate([skipping[1]]) == {"n_skipped": 1, "skipped": [ds.frames[1].token]}
    (broken / "holo" / "sdmap").rename(broken / "holo" / "sdmap-gone")
    with pytest.raises(InputError, match="no OSM coverage"):
        build_dataset(synth_config(broken), "val", train=False)[0]


def test_data_show_writes_the_figure(synth_root, tmp_path, capsys):
    from omegaconf import OmegaConf

    from holo.cli.main import main

    cfg_path = tmp_path / "cfg.yaml"
    OmegaConf.save(synth_config(synth_root), cfg_path)
    out = tmp_path / "show.png"
    assert main(["data", "show", str(cfg_path), "--index", "2", "--out", str(out), "data.noise_m=40"]) == 0
    assert out.stat().st_size > 20_000 and "ground truth in the tile frame" in capsys.readouterr().out
    assert main(["data", "show", str(cfg_path), "--index", "999"]) == 1
    assert "out of range" in capsys.readouterr().err


def test_truncated_images_and_broken_calibration_are_refused_or_skipped(synth_root, tmp_path):
    import json

    from holo.train.evaluate import evaluate

    broken = tmp_path / "broken"
    shutil.copytree(synth_root, broken, ignore=shutil.ignore_patterns("cache"))
    ds = build_dataset(synth_config(broken), "val", train=False)
    victim = ds.frames[1].cameras[2].image_path
    data = victim.read_bytes()
    victim.write_bytes(data[: len(data) // 2])  # OpenCV decodes the top half without an error
    with pytest.raises(InputError, match=rf"sample 1 .*image .*{victim.name} is truncated"):
        ds[1]
    # NaN intrinsics in the calibration of one camera of one keyframe (a new calibrated_sensor row).
    tables = {n: broken / "v1.0-holo" / f"{n}.json" for n in ("calibrated_sensor", "sample_data")}
    rows = {n: json.loads(p.read_text()) for n, p in tables.items()}
    sd_token = ds.adapter.nusc.get("sample", ds.frames[3].token)["data"]["CAM_BACK"]
    sd = next(r for r in rows["sample_data"] if r["token"] == sd_token)
    cs = dict(next(r for r in rows["calibrated_sensor"] if r["token"] == sd["calibrated_sensor_token"]))
    cs["token"], cs["camera_intrinsic"] = "nan-calibration", [[float("nan"), 0, 1], [0, 1, 1], [0, 0, 1]]
    rows["calibrated_sensor"].append(cs)
    sd["calibrated_sensor_token"] = cs["token"]
    for n, p in tables.items():
        p.write_text(json.dumps(rows[n]))
    ds = build_dataset(synth_config(broken), "val", train=False)
    nan = [i for i, f in enumerate(ds.frames) if not np.isfinite(f.cameras[4].intrinsics).all()]
    assert nan and ds.frames[nan[0]].cameras[4].name == "CAM_BACK"
    with pytest.raises(InputError, match=rf"sample {nan[0]} .*camera CAM_BACK: intrinsics has NaN"):
        ds[nan[0]]
    # data.on_error=skip: both kinds are counted, also when loader worker processes build the samples.
    cfg = synth_config(broken, base="template_oracle.yaml", on_error="skip")
    report = evaluate(cfg, None, split="val", num_workers=1)
    assert report["skipped"] == len(nan) + 1
    assert report["n"] == len(ds) - len(nan) - 1


def test_tables_with_a_repeated_token_or_a_file_outside_the_dataroot_are_refused(synth_root, tmp_path):
    """The devkit would keep the last of two rows with one token, and join any filename to the dataroot."""
    import json

    def broken_copy(name: str, edit):
        root = tmp_path / name
        shutil.copytree(synth_root, root, ignore=shutil.ignore_patterns("cache", "samples"))
        table = root / "v1.0-holo" / "sample_data.json"
        rows = json.loads(table.read_text())
        edit(rows)
        table.write_text(json.dumps(rows))
        return root

    def repeat(rows):
        rows.append({**rows[0], "filename": "samples/elsewhere.jpg"})

    root = broken_copy("repeated", repeat)
    with pytest.raises(InputError, match=r"sample_data\.json: token .* appears more than once"):
        build_dataset(synth_config(root), "val", train=False)
    for name, filename in (("up", "../../../../etc/passwd"), ("absolute", "/etc/passwd")):
        root = broken_copy(name, lambda rows, f=filename: [r.update(filename=f) for r in rows])
        with pytest.raises(InputError, match=r"sample_data\.json: sample_data .* outside the dataroot"):
            build_dataset(synth_config(root), "val", train=False)


def test_an_image_of_another_size_than_its_table_says_is_refused(synth_root, tmp_path):
    """Its intrinsics are of the table's size: used as they are, a resized image moves the yaw by degrees."""
    import cv2

    root = tmp_path / "resized"
    shutil.copytree(synth_root, root, ignore=shutil.ignore_patterns("cache"))
    ds = build_dataset(synth_config(root), "val", train=False)
    victim = ds.frames[0].cameras[1].image_path
    img = cv2.imread(str(victim))
    cv2.imwrite(str(victim), cv2.resize(img, (img.shape[1] // 2, img.shape[0] // 2)))
    h, w = img.shape[:2]
    with pytest.raises(
        InputError, match=rf"{victim.name} is {w // 2}x{h // 2} px, its table .* of {w}x{h} px"
    ):
        ds[0]


def test_a_split_naming_a_scene_the_tables_lack_is_refused(synth_root, tmp_path):
    import json

    root = tmp_path / "splits"
    shutil.copytree(synth_root, root, ignore=shutil.ignore_patterns("cache", "samples"))
    path = root / "holo" / "splits.json"
    splits = json.loads(path.read_text())
    splits["val"].append("scene-9999")
    path.write_text(json.dumps(splits))
    with pytest.raises(
        InputError, match=r"splits\.json: split 'val' names scene\(s\) the tables lack: scene-9999"
    ):
        build_dataset(synth_config(root), "val", train=False)


def test_a_damaged_map_cache_is_rebuilt(synth_root, tmp_path):
    """The cache is holo's own (its name carries the inputs' digest): a truncated file is built anew."""
    root = tmp_path / "cached"
    shutil.copytree(synth_root, root, ignore=shutil.ignore_patterns("cache"))
    first = build_dataset(synth_config(root), "val", train=False)[0]
    caches = sorted((root / "holo" / "cache").glob("*.npz"))
    assert caches
    for path in caches:
        path.write_bytes(path.read_bytes()[:100])
    again = build_dataset(synth_config(root), "val", train=False)[0]
    torch.testing.assert_close(again["map"], first["map"])
    assert all(path.stat().st_size > 100 for path in caches)


def test_a_cache_that_cannot_be_written_warns_and_the_samples_are_the_same(
    synth_root, tmp_path, monkeypatch, caplog
):
    """A full disk under the dataroot: the rasters are built in memory and used, the cache is skipped."""
    import errno
    import logging

    from holo.osm.raster import CityRaster

    root = tmp_path / "full"
    shutil.copytree(synth_root, root, ignore=shutil.ignore_patterns("cache"))
    reference = build_dataset(synth_config(synth_root), "val", train=False)[0]

    def full(self, path):
        raise OSError(errno.ENOSPC, "No space left on device", str(path))

    monkeypatch.setattr(CityRaster, "save", full)
    with caplog.at_level(logging.WARNING, logger="holo.data.maps"):
        sample = build_dataset(synth_config(root), "val", train=False)[0]
    torch.testing.assert_close(sample["map"], reference["map"])
    assert "cannot cache the map raster at" in caplog.text and "No space left on device" in caplog.text
    assert not list((root / "holo").glob("cache/*.npz"))


@pytest.mark.parametrize(
    ("table", "content", "says"),
    [
        ("sample.json", '[{"token": "a", ', r"sample\.json: not valid JSON"),
        ("scene.json", "", r"scene\.json: not valid JSON"),
        ("ego_pose.json", '{"token": "a"}', r"ego_pose\.json: holds a JSON dict, expected a list"),
        ("sensor.json", "[1, 2]", r"sensor\.json: record 0 is not an object with a string 'token'"),
        ("log.json", None, r"log\.json: missing"),
    ],
)
def test_a_damaged_table_is_named_in_one_line(synth_root, tmp_path, table, content, says):
    root = tmp_path / "damaged"
    shutil.copytree(synth_root, root, ignore=shutil.ignore_patterns("cache", "samples"))
    path = root / "v1.0-holo" / table
    if content is None:
        path.unlink()
    else:
        path.write_text(content)
    with pytest.raises(InputError, match=says):
        build_dataset(synth_config(root), "val", train=False)
