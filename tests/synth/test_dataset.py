"""The written dataset: devkit loading, HD map under the ego, geometry of the renders, the SD map."""

from __future__ import annotations

import json

import cv2
import numpy as np
import pytest
import shapely
import trimesh
from nuscenes.nuscenes import NuScenes
from nuscenes.utils.geometry_utils import view_points
from pyquaternion import Quaternion

from holo.data.nuscenes_map import open_map
from holo.osm import read_osm, resolve_origin
from holo.synth.rig import CAMERA_CHANNELS
from holo.synth.world import CLASSES


def _load(root, cfg) -> NuScenes:
    return NuScenes(cfg.version, str(root), verbose=False)


def test_devkit_loads_every_table_and_file(busy_dataset):
    root, src, cfg = busy_dataset
    nusc = _load(root, cfg)
    n_key = round(cfg.drive.duration_s * cfg.drive.keyframe_hz) + 1
    assert len(nusc.scene) == cfg.scenes
    assert len(nusc.sample) == cfg.scenes * n_key
    assert len(nusc.sample_data) == len(nusc.sample) * 6
    for scene in nusc.scene:
        assert nusc.get("log", scene["log_token"])["location"] == src.location
        s = nusc.get("sample", scene["first_sample_token"])
        count = 1
        while s["next"]:
            s = nusc.get("sample", s["next"])
            count += 1
        assert count == scene["nbr_samples"] == n_key
    for sample in nusc.sample:
        assert set(sample["data"]) == set(CAMERA_CHANNELS)
    for sd in nusc.sample_data:
        img = cv2.imread(str(root / sd["filename"]))
        assert img.shape == (cfg.resolution[1], cfg.resolution[0], 3)
        sem = cv2.imread(
            str(root / "holo" / "semantic" / sd["channel"] / f"{sd['token']}.png"), cv2.IMREAD_UNCHANGED
        )
        assert sem.shape == img.shape[:2] and sem.max() <= max(CLASSES.values())
    meta = json.loads((root / "holo" / "meta.json").read_text())
    splits = json.loads((root / "holo" / "splits.json").read_text())
    assert sorted(splits["train"] + splits["val"]) == sorted(s["name"] for s in nusc.scene) and splits["val"]
    assert meta["locations"][src.location]["origin"] == list(src.origin)
    assert (root / meta["locations"][src.location]["sdmap"]).is_file()


def test_cars_are_rendered(busy_dataset):
    root, _, cfg = busy_dataset
    nusc = _load(root, cfg)
    classes = set()
    for sd in nusc.sample_data:
        sem = cv2.imread(
            str(root / "holo" / "semantic" / sd["channel"] / f"{sd['token']}.png"), cv2.IMREAD_UNCHANGED
        )
        classes |= set(np.unique(sem).tolist())
    assert {
        CLASSES["sky"],
        CLASSES["road"],
        CLASSES["building"],
        CLASSES["car"],
        CLASSES["sidewalk"],
    } <= classes


def test_drivable_area_under_every_ego_pose(busy_dataset):
    root, src, cfg = busy_dataset
    nusc = _load(root, cfg)
    nmap = open_map(root, src.location)
    basemap = nusc.map[0]["mask"]
    for ep in nusc.ego_pose:
        x, y, _ = ep["translation"]
        mask = nmap.get_map_mask((x, y, 1.0, 1.0), 0.0, ["drivable_area"], (10, 10))
        assert mask.shape == (1, 10, 10) and mask.all()
        assert basemap.is_on_mask(np.array([x]), np.array([y]))[0]
    assert nmap.road_segment and nmap.lane
    _assert_map_polygons_valid(nmap)


def _assert_map_polygons_valid(nmap) -> None:
    tokens = [t for rec in nmap.drivable_area for t in rec["polygon_tokens"]]
    tokens += [rec["polygon_token"] for rec in (*nmap.road_segment, *nmap.lane)]
    bad = [shapely.is_valid_reason(p) for p in map(nmap.extract_polygon, tokens) if not p.is_valid]
    assert not bad, bad[:3]


def _project(nusc, sd, pts_world):
    """Devkit chain: world -> ego (ego_pose) -> camera (calibrated_sensor) -> pixels; returns (uv, depth)."""
    ep = nusc.get("ego_pose", sd["ego_pose_token"])
    cs = nusc.get("calibrated_sensor", sd["calibrated_sensor_token"])
    p = pts_world.T - np.array(ep["translation"])[:, None]
    p = Quaternion(ep["rotation"]).inverse.rotation_matrix @ p
    p = p - np.array(cs["translation"])[:, None]
    p = Quaternion(cs["rotation"]).inverse.rotation_matrix @ p
    uv = view_points(p, np.array(cs["camera_intrinsic"]), normalize=True)[:2]
    return uv.T, p[2], ep, cs


def _camera_centre(ep, cs):
    return np.array(ep["translation"]) + Quaternion(ep["rotation"]).rotation_matrix @ np.array(
        cs["translation"]
    )


def _check_points(nusc, root, cfg, pts, wanted, walls, rng, tol=0.05):
    hits = total = 0
    w, h = cfg.resolution
    for sample in nusc.sample[::3]:
        for ch in CAMERA_CHANNELS:
            sd = nusc.get("sample_data", sample["data"][ch])
            uv, depth, ep, cs = _project(nusc, sd, pts)
            c = np.rint(uv).astype(int)
            ok = (
                (depth > 2.0)
                & (depth < 40.0)
                & (c[:, 0] >= 0)
                & (c[:, 0] < w)
                & (c[:, 1] >= 0)
                & (c[:, 1] < h)
            )
            if not ok.any():
                continue
            centre = _camera_centre(ep, cs)
            vec = pts[ok] - centre
            dist = np.linalg.norm(vec, axis=1)
            first = walls.intersects_first(np.repeat(centre[None], ok.sum(), 0), vec / dist[:, None])
            locs = np.full(ok.sum(), np.inf)
            hit_rays = first >= 0
            if hit_rays.any():
                tri = walls.mesh.triangles[first[hit_rays]]
                n = walls.mesh.face_normals[first[hit_rays]]
                d = vec[hit_rays] / dist[hit_rays, None]
                locs[hit_rays] = np.einsum("ij,ij->i", tri[:, 0] - centre, n) / np.einsum("ij,ij->i", d, n)
            visible = locs >= dist - tol
            if not visible.any():
                continue
            sem = cv2.imread(
                str(root / "holo" / "semantic" / ch / f"{sd['token']}.png"), cv2.IMREAD_UNCHANGED
            )
            cc = c[ok][visible]
            hits += int(np.isin(sem[cc[:, 1], cc[:, 0]], wanted).sum())
            total += int(visible.sum())
    return hits, total


@pytest.fixture(scope="module")
def wall_mesh(clear_dataset):
    """What stands between a camera and the ground: walls and the map features' props."""
    _, src, _ = clear_dataset
    walls, props = src.world.walls, src.world.props
    return trimesh.ray.ray_pyembree.RayMeshIntersector(
        trimesh.Trimesh(
            np.concatenate([walls.vertices, props.vertices]),
            np.concatenate([walls.faces, props.faces + len(walls.vertices)]),
            process=False,
        )
    )


def test_drivable_points_project_onto_road_pixels(clear_dataset, wall_mesh):
    root, src, cfg = clear_dataset
    nusc = _load(root, cfg)
    nmap = open_map(root, src.location)
    polys = [nmap.extract_polygon(t) for rec in nmap.drivable_area for t in rec["polygon_tokens"]]
    inner = shapely.union_all(polys).buffer(-0.3)
    rng = np.random.default_rng(0)
    xy = rng.uniform(*np.reshape(inner.bounds, (2, 2)), size=(40000, 2))
    xy = xy[shapely.contains_xy(inner, xy[:, 0], xy[:, 1])]
    pts = np.c_[xy, np.zeros(len(xy))]
    paint = [CLASSES["road"], CLASSES["lane_marking"], CLASSES["crossing"]]
    hits, total = _check_points(nusc, root, cfg, pts, paint, wall_mesh, rng)
    assert total > 500
    assert hits / total >= 0.95, (hits, total)


def test_wall_points_project_onto_building_pixels(clear_dataset, wall_mesh):
    root, src, cfg = clear_dataset
    nusc = _load(root, cfg)
    walls = src.world.walls
    rng = np.random.default_rng(1)
    f = rng.integers(len(walls.faces), size=30000)
    bary = rng.dirichlet([1, 1, 1], size=len(f))
    pts = np.einsum("ij,ijk->ik", bary, walls.vertices[walls.faces[f]])
    # Keep points away from the wall's edges, where one pixel straddles a building and the sky or ground.
    h = np.array([src.world.buildings[b].height for b in walls.face_building[f]])
    u = np.einsum("ij,ij->i", pts[:, :2] - walls.face_p0[f], walls.face_dir[f])
    ln = np.array(
        [
            np.linalg.norm(
                walls.vertices[walls.faces[k]][:, :2].max(0) - walls.vertices[walls.faces[k]][:, :2].min(0)
            )
            for k in f
        ]
    )
    keep = (pts[:, 2] > 0.5) & (pts[:, 2] < h - 0.5) & (u > 0.5) & (u < ln - 0.5)
    hits, total = _check_points(nusc, root, cfg, pts[keep], [CLASSES["building"]], wall_mesh, rng)
    assert total > 500
    assert hits / total >= 0.95, (hits, total)


def test_sdmap_reads_back_with_the_recorded_drift(clear_dataset):
    root, src, _ = clear_dataset
    meta = json.loads((root / "holo" / "meta.json").read_text())
    loc = meta["locations"][src.location]
    lat, lon = loc["origin"]
    sd = read_osm(root / loc["sdmap"], resolve_origin(f"{lat!r},{lon!r}"), progress=False)
    world = src.world
    assert len(sd.roads) == len(world.roads) and len(sd.buildings) == len(world.buildings)
    true = np.concatenate([r.coords for r in world.roads])
    got = np.concatenate([r.coords for r in sd.roads])
    offset = (got - true).mean(0)
    # The mean of the per-node jitter (0.2 m each) over the nodes: 4 of its standard errors.
    tol = 4 * 0.2 / np.sqrt(len(true))
    np.testing.assert_allclose(offset, loc["error_model"]["drift_m"], atol=tol)
    np.testing.assert_allclose(offset, [3.0, -2.0], atol=tol)
    resid = got - true - offset
    assert 0.1 < resid.std() < 0.3  # the recorded per-node jitter of 0.2 m


@pytest.mark.slow
def test_helsinki_dataset_geometry(tmp_path):
    """The real extract end to end: devkit loading, drivable area under the ego, projected road points."""
    from conftest import small_config
    from holo.assets import helsinki_osm
    from holo.synth.generate import generate
    from holo.synth.sources import from_osm
    from holo.synth.world import WorldConfig

    osm = helsinki_osm()
    src = from_osm(osm, 0, WorldConfig(parked_car_fraction=0.0))
    cfg = small_config(scenes=1, traffic_per_scene=0)
    root = tmp_path / "hel"
    generate(root, src.world, src.origin, src.location, cfg, progress=False)
    nusc = _load(root, cfg)
    nmap = open_map(root, "helsinki")
    _assert_map_polygons_valid(nmap)
    for ep in nusc.ego_pose:
        x, y, _ = ep["translation"]
        assert nmap.get_map_mask((x, y, 1.0, 1.0), 0.0, ["drivable_area"], (10, 10)).all()
    walls = src.world.walls
    mesh = trimesh.ray.ray_pyembree.RayMeshIntersector(
        trimesh.Trimesh(walls.vertices, walls.faces, process=False)
    )
    ego = np.array([ep["translation"][:2] for ep in nusc.ego_pose])
    inner = shapely.intersection(src.world.drivable.buffer(-0.3), shapely.MultiPoint(ego).buffer(45.0))
    rng = np.random.default_rng(0)
    xy = rng.uniform(*np.reshape(inner.bounds, (2, 2)), size=(40000, 2))
    xy = xy[shapely.contains_xy(inner, xy[:, 0], xy[:, 1])]
    hits, total = _check_points(
        nusc, root, cfg, np.c_[xy, np.zeros(len(xy))], [CLASSES["road"], CLASSES["lane_marking"]], mesh, rng
    )
    assert total > 500 and hits / total >= 0.95, (hits, total)


def test_car_annotations_match_the_renders(busy_dataset):
    root, _, cfg = busy_dataset
    nusc = _load(root, cfg)
    assert nusc.sample_annotation and nusc.instance
    for inst in nusc.instance:
        tokens, t = [], inst["first_annotation_token"]
        while t:
            tokens.append(t)
            t = nusc.get("sample_annotation", t)["next"]
        assert len(tokens) == inst["nbr_annotations"] and tokens[-1] == inst["last_annotation_token"]
    w, h = cfg.resolution
    checked = on_car = 0
    for ann in nusc.sample_annotation:
        assert nusc.get("attribute", ann["attribute_tokens"][0])["name"] in (
            "vehicle.moving",
            "vehicle.parked",
        )
        if ann["visibility_token"] != "4":
            continue
        sample = nusc.get("sample", ann["sample_token"])
        box = nusc.get_box(ann["token"])
        seen = False
        for ch in CAMERA_CHANNELS:
            sd = nusc.get("sample_data", sample["data"][ch])
            uv, depth, _, _ = _project(nusc, sd, box.center[None])
            u, v = np.rint(uv[0]).astype(int)
            if depth[0] > 1.0 and 0 <= u < w and 0 <= v < h:
                sem = cv2.imread(
                    str(root / "holo" / "semantic" / ch / f"{sd['token']}.png"), cv2.IMREAD_UNCHANGED
                )
                seen |= bool(sem[v, u] == CLASSES["car"])
        checked += 1
        on_car += seen
    assert checked >= 5 and on_car / checked >= 0.9, (on_car, checked)


def test_no_car_overlaps_the_ego(busy_dataset):
    from holo.synth.generate import ego_body_poses
    from holo.synth.world import car_footprints

    root, _, cfg = busy_dataset
    nusc = _load(root, cfg)
    assert any(
        nusc.get("attribute", a["attribute_tokens"][0])["name"] == "vehicle.moving"
        for a in nusc.sample_annotation
    )
    for ann in nusc.sample_annotation:
        sample = nusc.get("sample", ann["sample_token"])
        ep = nusc.get("ego_pose", nusc.get("sample_data", sample["data"]["CAM_FRONT"])["ego_pose_token"])
        yaw = Quaternion(ep["rotation"]).yaw_pitch_roll[0]
        ego = car_footprints(ego_body_poses(np.array([[*ep["translation"][:2], yaw]])))[0]
        box = shapely.Polygon(nusc.get_box(ann["token"]).bottom_corners()[:2].T)
        assert not box.intersects(ego)


def test_truth_map_is_the_world_without_errors(clear_dataset):
    root, src, _ = clear_dataset
    meta = json.loads((root / "holo" / "meta.json").read_text())
    loc = meta["locations"][src.location]
    lat, lon = loc["origin"]
    truth = read_osm(root / loc["truth"], resolve_origin(f"{lat!r},{lon!r}"), progress=False)
    assert len(truth.roads) == len(src.world.roads) and len(truth.buildings) == len(src.world.buildings)
    got = np.concatenate([r.coords for r in truth.roads])[:, :2]
    np.testing.assert_allclose(got, np.concatenate([r.coords for r in src.world.roads])[:, :2], atol=0.01)


@pytest.mark.parametrize("drift", ["corrected", "uncorrected"])
def test_sdmap_drift_correction_aligns_the_sdmap_with_the_world(clear_dataset, drift):
    """With the recorded drift (3, -2) m corrected, SD-map buildings at the true pose match the true
    world's (only the 0.2 m jitter remains); uncorrected, they are 3.6 m off."""
    from holo.data.maps import MapProvider
    from holo.data.nuscenes import NuScenesAdapter
    from holo.geometry import GridSpec

    root, _, _ = clear_dataset
    adapter = NuScenesAdapter(root, "v1.0-holo", sdmap_drift=drift)
    frame = adapter.frames("all")[0]
    maps = MapProvider(adapter, root / "holo" / f"cache-{drift}")
    grid = GridSpec(64, 64, 0.5)
    sd = maps.raster(frame.location, "bev_osm", 0.5).tile(*frame.ego_pose, grid)[1] > 0.5
    true = maps.raster(frame.location, "bev_truth", 0.5).tile(*frame.ego_pose, grid)[1] > 0.5
    iou = (sd & true).sum() / max(1, (sd | true).sum())
    assert (iou > 0.85) if drift == "corrected" else (iou < 0.7), iou
    tiles = maps.sample_tiles(frame.location, frame.ego_pose, frame.ego_pose, grid, grid, "hd_drivable")
    np.testing.assert_array_equal(tiles.bev_target[1] > 0.5, true)  # BEV buildings from the true world
    sd_tiles = maps.sample_tiles(
        frame.location, frame.ego_pose, frame.ego_pose, grid, grid, "hd_drivable", "sdmap"
    )
    np.testing.assert_array_equal(sd_tiles.bev_target[1] > 0.5, sd)
