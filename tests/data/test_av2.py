"""Argoverse 2: ``holo synth --format av2`` writes the sensor-dataset layout, ``AV2Adapter`` reads it back
(poses, calibration, keyframes, city, OSM, drivable areas), the AV2 config trains and evaluates on it,
bad input gets one clear error, and the official ``av2`` package reads the same files."""

import json
import math
import os
import shutil
import sys

import numpy as np
import pytest
import shapely
import torch

from holo.config import load_config
from holo.data.av2 import (
    EXTRINSICS_FILE,
    INTRINSICS_FILE,
    MAX_CAMERA_OFFSET_NS,
    POSES_FILE,
    RING_CAMERAS,
    AV2Adapter,
    drivable_areas,
    nearest,
    select_keyframes,
)
from holo.data.datamodule import build_adapter, build_dataset
from holo.data.nuscenes import quaternion_matrix
from holo.errors import InputError
from holo.osm import read_osm, resolve_origin
from holo.synth.av2_writer import EGO_ORIGIN_HEIGHT_M, hole_free
from holo.synth.rig import _AV2_54BC, av2_rig
from holo_testing import CONFIGS, train_and_evaluate

SIZE = (128, 96)  # the fixture's landscape image size (ring_front_center: 96 x 128)


def _config(root, tmp_path, name="holo_av2.yaml", *extra):
    return load_config(
        CONFIGS / name,
        [f"data.dataroot={root}", f"data.cache_dir={tmp_path / 'cache'}", "data.image_size=[64,176]", *extra],
    )


def _logs(root, split):
    return sorted(p for p in (root / split).iterdir())


def _write_feather(path, columns):
    import pyarrow as pa
    from pyarrow import feather

    feather.write_feather(pa.table(columns), str(path))


def _rot(yaw):
    return np.array([[math.cos(yaw), -math.sin(yaw)], [math.sin(yaw), math.cos(yaw)]])


def _read_feather(path):
    from pyarrow import feather

    t = feather.read_table(path)
    return {c: t.column(c).to_numpy() for c in t.column_names}


def test_the_writer_lays_out_an_av2_sensor_dataset(av2_root):
    assert sorted(p.name for p in av2_root.iterdir()) == ["holo", "osm", "train", "val"]
    assert (av2_root / "osm" / "PIT.osm").is_file()
    for split in ("train", "val"):
        (log,) = _logs(av2_root, split)  # one log each
        assert len(log.name) == 36 and log.name.count("-") == 4  # a UUID, as AV2 log ids
        for f in (POSES_FILE, EXTRINSICS_FILE, INTRINSICS_FILE):
            assert (log / f).is_file()
        (map_file,) = (log / "map").iterdir()
        assert map_file.name == f"log_map_archive_{log.name}____PIT_city_0.json"
        cams = sorted(p.name for p in (log / "sensors" / "cameras").iterdir())
        assert cams == sorted(RING_CAMERAS)
        stamps = {c: sorted(p.name for p in (log / "sensors" / "cameras" / c).iterdir()) for c in cams}
        assert len({tuple(s) for s in stamps.values()}) == 1 and len(stamps[cams[0]]) == 6  # 2.5 s at 2 Hz
        from PIL import Image

        for c in cams:
            with Image.open(log / "sensors" / "cameras" / c / stamps[c][0]) as im:
                assert im.size == ((SIZE[1], SIZE[0]) if c == "ring_front_center" else SIZE)


def test_the_rig_is_the_published_one_scaled():
    cams = av2_rig(2048, 1550)
    assert tuple(c.channel for c in cams) == RING_CAMERAS
    front = cams[0]
    assert (front.width, front.height) == (1550, 2048) and all(
        (c.width, c.height) == (2048, 1550) for c in cams[1:]
    )
    np.testing.assert_allclose(front.intrinsic[0], [1773.504272, 0.0, 775.826693])
    # Optical axes: front, +-45, +-99, +-153 degrees of yaw; camera x right, y down (OpenCV, as holo).
    yaws = [math.degrees(math.atan2(c.rotation_matrix[1, 2], c.rotation_matrix[0, 2])) for c in cams]
    np.testing.assert_allclose(yaws, [0.3, 45.3, -44.8, 99.2, -98.9, 153.3, -152.9], atol=0.1)
    np.testing.assert_allclose(front.rotation_matrix[:, 0], [0, -1, 0], atol=0.02)  # x right
    np.testing.assert_allclose(front.rotation_matrix[:, 1], [0, 0, -1], atol=0.02)  # y down
    half = av2_rig(1024, 775)
    np.testing.assert_allclose(half[1].intrinsic[0, 0], cams[1].intrinsic[0, 0] / 2)


def test_the_adapter_reproduces_the_rendered_poses_and_calibration(av2_synth):
    root, _, drives = av2_synth
    adapter = AV2Adapter(root)
    k_expected = {c.channel: c.intrinsic for c in av2_rig(*SIZE)}
    for split, drive in (("train", drives[0]), ("val", drives[1])):
        frames = adapter.frames(split)
        (log,) = _logs(root, split)
        assert len(frames) == len(drive.t) == 6
        assert {f.scene for f in frames} == {log.name} and {f.location for f in frames} == {"PIT"}
        poses = np.array([f.ego_pose for f in frames])
        np.testing.assert_allclose(poses[:, :2], drive.xy, atol=1e-9)
        np.testing.assert_allclose(np.angle(np.exp(1j * (poses[:, 2] - drive.yaw))), 0.0, atol=1e-9)
        stamps = np.array([int(f.token.rsplit("_", 1)[1]) for f in frames])
        np.testing.assert_array_equal(np.diff(stamps), np.round(np.diff(drive.t) * 1e9).astype(np.int64))
        for f in frames:
            assert tuple(c.name for c in f.cameras) == RING_CAMERAS
            for cam in f.cameras:
                t, q, _ = _AV2_54BC[cam.name]
                np.testing.assert_allclose(cam.intrinsics, k_expected[cam.name], atol=1e-9)
                np.testing.assert_allclose(cam.sensor2ego_rot, quaternion_matrix(q), atol=1e-12)
                np.testing.assert_allclose(cam.sensor2ego_trans, t, atol=1e-12)
                assert cam.image_path.is_file() and cam.image_path.stem == f.token.rsplit("_", 1)[1]
    z = _read_feather(_logs(root, "train")[0] / POSES_FILE)["tz_m"]
    np.testing.assert_array_equal(z, EGO_ORIGIN_HEIGHT_M)  # AV2's ego origin: the rear axle's centre


def test_a_sample_has_the_contract_shapes(av2_root, tmp_path):
    cfg = _config(av2_root, tmp_path)
    assert cfg.data.dataset == "av2" and cfg.data.n_cameras == 7
    val = build_dataset(cfg, "val", train=False)
    s = val[0]
    assert s["images"].shape == (7, 3, 64, 176) and s["images"].dtype == torch.float32
    assert s["intrinsics"].shape == (7, 3, 3) and s["sensor2ego_rot"].shape == (7, 3, 3)
    assert s["sensor2ego_trans"].shape == (7, 3) and s["post_rot"].shape == (7, 3, 3)
    assert s["map"].shape == (2, 256, 256) and s["map_target"].shape == (2, 256, 256)
    assert s["bev_target"].shape == (2, 256, 256) and s["H_gt"].shape == (3, 3)
    assert s["corners_gt"].shape == (4, 2) and s["location"] == "PIT"
    assert s["bev_target"][0].mean() > 0.05  # the HD drivable area of the log maps under the ego
    assert s["map"][0].sum() > 0 and s["map"][1].sum() > 0  # OSM roads and buildings around the prior
    train = build_dataset(cfg, "train", train=True, maps=val.maps)
    assert train[0]["images"].shape[0] == cfg.data.train_cameras == 6


def test_the_log_maps_hold_the_true_drivable_area(av2_synth):
    root, world, drives = av2_synth
    lm = AV2Adapter(root).location_maps("PIT")
    assert lm.origin == "PIT" and lm.osm_path == root / "osm" / "PIT.osm"
    assert all(not p.interiors for p in lm.hd_drivable)  # AV2 drivable areas are simple rings
    for log, drive in zip((*_logs(root, "train"), *_logs(root, "val")), drives, strict=True):
        data = json.loads(next((log / "map").iterdir()).read_text())
        assert set(data) == {"drivable_areas", "lane_segments", "pedestrian_crossings"}
        x0, y0 = drive.xy.min(0) - 150.0
        x1, y1 = drive.xy.max(0) + 150.0
        truth = shapely.clip_by_rect(world.drivable, x0, y0, x1, y1)
        got = shapely.union_all(
            [
                shapely.Polygon([(v["x"], v["y"]) for v in a["area_boundary"]])
                for a in data["drivable_areas"].values()
            ]
        )
        assert shapely.symmetric_difference(got, truth).area < 1e-3 * truth.area


def test_hole_free_pieces_cover_the_polygon_exactly():
    outer = shapely.box(0, 0, 100, 60)
    holes = [shapely.box(10, 10, 30, 50), shapely.box(40, 10, 60, 20), shapely.box(70, 30, 90, 50)]
    poly = shapely.difference(outer, shapely.union_all(holes))
    pieces = hole_free(poly)
    assert all(not p.interiors for p in pieces)
    assert sum(p.area for p in pieces) == pytest.approx(poly.area)
    assert shapely.symmetric_difference(shapely.union_all(pieces), poly).area < 1e-6


def test_the_osm_projects_back_onto_the_world_with_the_city_frame(av2_synth):
    """The SD map is written in WGS84 about Pittsburgh: read with resolve_origin('PIT') (UTM 17 minus the
    origin, AV2's city frame) it lies on the world to ~1 cm; a tangent-plane (ENU) reading would not."""
    root, world, _ = av2_synth
    lm = build_adapter(load_config(CONFIGS / "holo_av2.yaml", [f"data.dataroot={root}"]).data).location_maps(
        "PIT", with_hd=False
    )
    osm = read_osm(lm.osm_path, resolve_origin(lm.origin), progress=False)
    truth = np.concatenate([r.coords[:, :2] for r in world.roads])
    got = np.concatenate([r.coords[:, :2] for r in osm.roads])
    np.testing.assert_allclose(got, truth, atol=0.02)
    nodes = resolve_origin("PIT").unproject(truth)
    assert np.abs(nodes[:, 1] - 40.4418).max() < 0.02 and np.abs(nodes[:, 0] + 80.0129).max() < 0.02
    a = resolve_origin("PIT")
    enu = read_osm(lm.osm_path, resolve_origin(f"{a.lat0!r},{a.lon0!r}"), progress=False)
    off = np.linalg.norm(np.concatenate([r.coords[:, :2] for r in enu.roads]) - truth, axis=1)
    assert off.mean() > 1.0  # UTM grid convergence (~0.65 deg here) and scale


def test_keyframes_follow_a_2hz_grid_on_20hz_images():
    rng = np.random.default_rng(0)
    stamps = np.sort(np.arange(0, 15_000_000_000, 50_000_000) + rng.integers(-2_000_000, 2_000_000, 300))
    idx = select_keyframes(stamps, 2.0)
    assert len(idx) == 31  # 0, 0.5, ..., 15 s (the last image, 14.95 s, is nearest to 15 s)
    np.testing.assert_allclose(np.diff(stamps[idx]), 500_000_000, atol=55_000_000)
    np.testing.assert_allclose(np.diff(stamps[idx])[:-1], 500_000_000, atol=5_000_000)
    assert len(select_keyframes(stamps, None)) == 300
    two_hz = np.arange(6) * 500_000_000 + 7
    np.testing.assert_array_equal(select_keyframes(two_hz, 2.0), np.arange(6))
    np.testing.assert_array_equal(
        nearest(np.array([0, 10, 20]), np.array([-5, 4, 6, 15, 99])), [0, 0, 1, 1, 2]
    )


@pytest.fixture
def log_copy(av2_root, tmp_path):
    """A writable copy of the dataset (one train log, one val log)."""
    root = tmp_path / "av2"
    shutil.copytree(av2_root, root, ignore=shutil.ignore_patterns("cache"))
    return root, _logs(root, "train")[0]


def test_a_late_camera_gets_the_ego_motion_in_its_extrinsics(log_copy):
    """Real AV2 cameras fire at different times: an image 30 ms after the keyframe is taken, and its
    extrinsics carry the ego's motion in those 30 ms (pose interpolated), so the camera's world position
    is the one at its own time; 200 ms off, the keyframe is dropped."""
    root, log = log_copy
    folder = log / "sensors" / "cameras" / "ring_rear_left"
    files = sorted(folder.iterdir())
    late = 30_000_000
    for p in files:
        p.rename(folder / f"{int(p.stem) + late}.jpg")
    frames = AV2Adapter(root).frames("train")
    assert len(frames) == 6
    poses = _read_feather(log / POSES_FILE)
    t, _, _ = _AV2_54BC["ring_rear_left"]
    for k in (0, 3):
        f = frames[k]
        cam = f.cameras[RING_CAMERAS.index("ring_rear_left")]
        assert cam.image_path.name == f"{int(files[k].stem) + late}.jpg"
        ts = int(files[k].stem) + late
        x, y = (np.interp(ts, poses["timestamp_ns"], poses[c]) for c in ("tx_m", "ty_m"))
        quats = np.stack([poses[c] for c in ("qw", "qx", "qy", "qz")], -1)
        yaws = np.unwrap([math.atan2(m[1, 0], m[0, 0]) for m in map(quaternion_matrix, quats)])
        yaw = np.interp(ts, poses["timestamp_ns"], yaws)
        world_then = np.array([x, y]) + _rot(yaw) @ np.asarray(t[:2])
        ex, ey, eyaw = f.ego_pose
        np.testing.assert_allclose(
            np.array([ex, ey]) + _rot(eyaw) @ cam.sensor2ego_trans[:2], world_then, atol=1e-6
        )
        _, q, _ = _AV2_54BC["ring_rear_left"]
        rz = np.eye(3)
        rz[:2, :2] = _rot(yaw - eyaw)
        np.testing.assert_allclose(cam.sensor2ego_rot, rz @ quaternion_matrix(q), atol=1e-9)
    for p in sorted(folder.iterdir()):
        p.rename(folder / f"{int(p.stem) - late + 200_000_000}.jpg")
    assert 200_000_000 > MAX_CAMERA_OFFSET_NS
    assert AV2Adapter(root).frames("train") == []


def test_missing_files_and_columns_are_named(log_copy, tmp_path):
    root, log = log_copy
    adapter = AV2Adapter(root)
    cols = _read_feather(log / POSES_FILE)
    _write_feather(log / POSES_FILE, {k: v for k, v in cols.items() if k != "qw"})
    with pytest.raises(InputError, match=r"city_SE3_egovehicle.feather has no column 'qw'"):
        adapter.frames("train")
    bad = {k: v.copy() for k, v in cols.items()}
    bad["tx_m"][2] = np.nan
    _write_feather(log / POSES_FILE, bad)
    with pytest.raises(InputError, match=r"city_SE3_egovehicle.feather: column 'tx_m' has NaN"):
        adapter.frames("train")
    _write_feather(log / POSES_FILE, cols)
    (log / INTRINSICS_FILE).unlink()
    with pytest.raises(InputError, match=r"calibration/intrinsics.feather does not exist"):
        adapter.frames("train")
    val = _logs(root, "val")[0]
    ext = _read_feather(val / EXTRINSICS_FILE)
    _write_feather(val / EXTRINSICS_FILE, {k: v[1:] for k, v in ext.items()})
    with pytest.raises(
        InputError, match=r"egovehicle_SE3_sensor.feather has no row for sensor_name 'ring_front_center'"
    ):
        adapter.frames("val")
    (val / EXTRINSICS_FILE).write_bytes(b"not a feather file")
    with pytest.raises(InputError, match=r"cannot read .*egovehicle_SE3_sensor.feather as a feather table"):
        adapter.frames("val")
    _write_feather(val / EXTRINSICS_FILE, ext)
    shutil.rmtree(val / "sensors" / "cameras" / "ring_side_right")
    with pytest.raises(
        InputError, match=r"has no images of camera ring_side_right: .*ring_side_right does not"
    ):
        adapter.frames("val")
    shutil.rmtree(val / "map")
    with pytest.raises(InputError, match=r"no log_map_archive_\*.json: a log's city is read"):
        adapter.frames("val")
    with pytest.raises(InputError, match=r"unknown split 'test'.*found: train, val"):
        adapter.frames("test")
    (tmp_path / "empty").mkdir()
    with pytest.raises(InputError, match="holds none of the Argoverse 2 split folders"):
        AV2Adapter(tmp_path / "empty")


def test_bad_settings_and_missing_maps_are_named(log_copy):
    root, log = log_copy
    with pytest.raises(InputError, match=r"data.cameras \['CAM_FRONT'\]"):
        AV2Adapter(root, cameras=("CAM_FRONT",))
    with pytest.raises(InputError, match=r"config key 'data\.keyframe_hz': Value 'fast'"):
        load_config(CONFIGS / "holo_av2.yaml", [f"data.dataroot={root}", "data.keyframe_hz=fast"])
    bad_hz = load_config(CONFIGS / "holo_av2.yaml", [f"data.dataroot={root}", "data.keyframe_hz=-2"])
    with pytest.raises(InputError, match=r"data.keyframe_hz must be a positive rate in Hz or null.*-2"):
        build_adapter(bad_hz.data)
    one = ["data.cameras=[ring_side_left]", "data.keyframe_hz=null"]
    adapter = build_adapter(load_config(CONFIGS / "holo_av2.yaml", [f"data.dataroot={root}", *one]).data)
    assert [len(f.cameras) for f in adapter.frames("train")] == [1] * 6
    with pytest.raises(InputError, match=r"city 'MIA' has no OSM coverage: .*MIA.osm.pbf does not exist"):
        adapter.location_maps("MIA")
    (map_file,) = (log / "map").iterdir()
    map_file.rename(log / "map" / "log_map_archive_x____XYZ_city_1.json")
    with pytest.raises(InputError, match=r"no known city in the name"):
        AV2Adapter(root).frames("train")


def test_a_missing_pyarrow_is_one_line_naming_the_extra(av2_root, monkeypatch):
    monkeypatch.setitem(sys.modules, "pyarrow", None)
    monkeypatch.setitem(sys.modules, "pyarrow.feather", None)
    with pytest.raises(InputError) as err:
        AV2Adapter(av2_root)
    assert "pip install 'holo[av2]'" in str(err.value) and len(str(err.value).splitlines()) == 1


def test_the_cpu_config_reads_it(av2_root, tmp_path):
    cfg = _config(av2_root, tmp_path, "holo_av2_cpu.yaml")
    s = build_dataset(cfg, "val", train=False)[0]
    assert s["images"].shape == (7, 3, 64, 176) and s["map"].shape == (2, 128, 128)


@pytest.mark.slow
def test_the_av2_config_trains_and_evaluates_on_it(av2_root, tmp_path):
    args = [f"data.dataroot={av2_root}", f"data.cache_dir={tmp_path / 'cache'}", "data.image_size=[64,176]"]
    train_and_evaluate("configs/holo_av2.yaml", tmp_path / "run", args)


def test_the_official_av2_package_reads_it(av2_root):
    """av2's own readers (``AV2SensorDataLoader``, ``read_city_SE3_ego``, ``PinholeCamera.from_feather``,
    ``ArgoverseStaticMap``) load the synthetic logs and agree with the adapter. Skipped where ``av2`` (with
    its import-time dependencies pandas, universal-pathlib, numba) is not installed, except under
    ``HOLO_REQUIRE_AV2=1`` (``make test``'s run in ``.venv-av2``), where its absence fails."""
    if os.environ.get("HOLO_REQUIRE_AV2") != "1":
        pytest.importorskip("av2.datasets.sensor.av2_sensor_dataloader", exc_type=ImportError)
    from av2.datasets.sensor.av2_sensor_dataloader import AV2SensorDataLoader
    from av2.map.map_api import ArgoverseStaticMap
    from av2.utils.io import read_city_SE3_ego, read_ego_SE3_sensor

    adapter = AV2Adapter(av2_root)
    for split in ("train", "val"):
        loader = AV2SensorDataLoader(av2_root / split, av2_root / split)
        (log_id,) = loader.get_log_ids()
        frames = adapter.frames(split)
        assert loader.get_city_name(log_id) == "PIT" == frames[0].location
        poses = read_city_SE3_ego(av2_root / split / log_id)
        sensors = read_ego_SE3_sensor(av2_root / split / log_id)
        assert set(RING_CAMERAS) <= set(sensors)
        for f in frames:
            ts = int(f.token.rsplit("_", 1)[1])
            pose = loader.get_city_SE3_ego(log_id, ts)
            np.testing.assert_allclose(pose.translation, poses[ts].translation)
            np.testing.assert_allclose(pose.translation[:2], f.ego_pose[:2], atol=1e-9)
            yaw = math.atan2(pose.rotation[1, 0], pose.rotation[0, 0])
            assert abs(math.remainder(yaw - f.ego_pose[2], 2 * math.pi)) < 1e-9
            for cam in f.cameras:
                pin = loader.get_log_pinhole_camera(log_id, cam.name)
                np.testing.assert_allclose(pin.intrinsics.K, cam.intrinsics, atol=1e-9)
                np.testing.assert_allclose(pin.ego_SE3_cam.rotation, cam.sensor2ego_rot, atol=1e-9)
                np.testing.assert_allclose(pin.ego_SE3_cam.translation, cam.sensor2ego_trans, atol=1e-9)
                assert loader.get_closest_img_fpath(log_id, cam.name, ts) == cam.image_path
                from PIL import Image

                with Image.open(cam.image_path) as im:
                    assert im.size == (pin.width_px, pin.height_px)
                # A ground point 8 m out along the optical axis projects to the same pixel both ways.
                p_ego = cam.sensor2ego_trans + 8.0 * cam.sensor2ego_rot[:, 2] + np.array([0, 0, -1.0])
                uv, _, _ = pin.project_ego_to_img(p_ego[None])
                pc = cam.sensor2ego_rot.T @ (p_ego - cam.sensor2ego_trans)
                np.testing.assert_allclose(uv[0], (cam.intrinsics @ pc)[:2] / pc[2], atol=1e-6)
        static = ArgoverseStaticMap.from_map_dir(av2_root / split / log_id / "map", build_raster=False)
        theirs = [shapely.Polygon(a.xyz[:, :2]) for a in static.vector_drivable_areas.values()]
        ours = drivable_areas(next((av2_root / split / log_id / "map").iterdir()))
        assert len(theirs) == len(ours) > 0
        assert shapely.symmetric_difference(shapely.union_all(theirs), shapely.union_all(ours)).area < 1e-6


def test_holo_synth_format_av2_from_the_command_line(tmp_path, capsys):
    from holo.cli.main import main

    out = tmp_path / "av2"
    argv = ["synth", "--procedural", "--out", str(out), "--scenes", "2", "--duration", "1", "--traffic", "0"]
    assert (
        main([*argv, "--format", "av2", "--av2-city", "wdc", "--image-size", "96x72", "--no-progress"]) == 0
    )
    assert "as Argoverse 2 (WDC)" in capsys.readouterr().err
    frames = AV2Adapter(out).frames("all")
    assert {f.location for f in frames} == {"WDC"} and (out / "osm" / "WDC.osm").is_file()
    assert frames[0].cameras[0].image_path.parent.name == "ring_front_center"
    meta = json.loads((out / "holo" / "meta.json").read_text())
    assert meta["layout"] == "av2" and meta["city"] == "WDC"
    assert main([*argv, "--overwrite", "--format", "av2", "--av2-city", "XYZ"]) == 1
    assert "unknown Argoverse 2 city 'XYZ'" in capsys.readouterr().err
    assert main([*argv, "--overwrite", "--format", "av2", "--nuscenes-location", "boston-seaport"]) == 1
    assert "does not go with --format av2" in capsys.readouterr().err


def test_data_cameras_selects_nuscenes_cameras_too(synth_root):
    cfg = load_config(
        CONFIGS / "holo_nuscenes.yaml", [f"data.dataroot={synth_root}", "data.cameras=[CAM_BACK]"]
    )
    frames = build_adapter(cfg.data).frames("val")
    assert {tuple(c.name for c in f.cameras) for f in frames} == {("CAM_BACK",)}
    with pytest.raises(InputError, match=r"config key 'data\.cameras': .*not a ListConfig"):
        load_config(CONFIGS / "holo_nuscenes.yaml", [f"data.dataroot={synth_root}", "data.cameras=CAM_BACK"])


def test_a_synthetic_root_gets_its_drift_corrected_and_its_true_world(av2_root, tmp_path):
    """As for synthetic nuScenes: the SD map's recorded constant drift is taken out unless
    data.sdmap_drift=uncorrected, and the true world (error-free, never shifted) is the building target."""
    root = tmp_path / "root"
    shutil.copytree(av2_root, root)
    meta_path = root / "holo" / "meta.json"
    meta = json.loads(meta_path.read_text())
    meta["error_model"]["drift_m"] = [1.5, -0.75]
    meta_path.write_text(json.dumps(meta))
    maps = AV2Adapter(root).location_maps("PIT", with_hd=False)
    assert maps.offset_m == (-1.5, 0.75)
    assert maps.truth_path == root / "holo" / "truth" / "PIT.osm" and maps.truth_path.is_file()
    assert AV2Adapter(root, sdmap_drift="uncorrected").location_maps("pit", with_hd=False).offset_m == (
        0.0,
        0.0,
    )
    with pytest.raises(InputError, match=r"data\.sdmap_drift must be one of"):
        AV2Adapter(root, sdmap_drift="yes")
    meta_path.unlink()  # what real AV2 looks like
    maps = AV2Adapter(root).location_maps("PIT", with_hd=False)
    assert maps.offset_m == (0.0, 0.0) and maps.truth_path is None


def test_the_true_world_file_lies_on_the_world(av2_synth):
    root, world, _ = av2_synth
    truth = read_osm(root / "holo" / "truth" / "PIT.osm", resolve_origin("PIT"), progress=False)
    assert len(truth.buildings) == len(world.buildings) and len(truth.roads) == len(world.roads)
    got = np.concatenate([r.coords[:, :2] for r in truth.roads])
    np.testing.assert_allclose(got, np.concatenate([r.coords[:, :2] for r in world.roads]), atol=0.02)
