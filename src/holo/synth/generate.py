"""End-to-end generation of a synthetic nuScenes (or Argoverse 2) dataset from a world."""

from __future__ import annotations

import logging
import re
import shutil
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING

import cv2
import numpy as np
import shapely

from holo.data import synth_layout
from holo.errors import InputError
from holo.files import nearest_existing
from holo.log import progress_bar
from holo.synth.annotate import CAR_SIZE, car_visibility, visibility_level
from holo.synth.lighting import CONDITIONS, sample_lighting
from holo.synth.nuscenes_writer import (
    MapExpansion,
    NuScenesTables,
    Tokens,
    basemap,
    staged_directory,
    write_bytes,
    write_json,
)
from holo.synth.render import Renderer, ground_raster
from holo.synth.rig import nuscenes_rig
from holo.synth.sdmap import TRUE_WORLD, ErrorModel, write_sdmap
from holo.synth.trajectory import DriveConfig, Trajectory, drive
from holo.synth.world import CLASSES, World, car_footprints

log = logging.getLogger(__name__)

if TYPE_CHECKING:
    from holo.synth.av2_writer import AV2Layout

#: Distance (m) from the rear axle (ego origin) forward to the centre of the ego's body.
EGO_CENTRE_AHEAD_M = 1.3
#: Rendered image sizes accepted (width x height): below, a camera sees too little to localize with; above,
#: one frame of six cameras takes hundreds of MiB.
MIN_IMAGE_SIZE = (64, 36)
MAX_IMAGE_SIDE = 4096


@dataclass(frozen=True)
class SynthConfig:
    """Settings of one generated dataset."""

    scenes: int = 4
    seed: int = 0
    #: Width x height (px) of the rendered images: the cameras' convention (nuScenes' 1600x900), where
    #: holo's network inputs (``data.image_size``) are height, width.
    resolution: tuple[int, int] = (800, 450)
    version: str = "v1.0-holo"
    drive: DriveConfig = field(default_factory=DriveConfig)
    error_model: ErrorModel = field(default_factory=ErrorModel)
    traffic_per_scene: int = 6
    #: Fraction of the scenes in the validation split (the last ones); 1 puts every scene there.
    val_fraction: float = 0.25
    ground_mpp: float = 0.1
    view_margin_m: float = 150.0
    jpeg_quality: int = 90
    conditions: tuple[str, ...] = tuple(CONDITIONS)
    annotate_radius_m: float = 50.0
    #: Northern fraction of the world reserved for the validation drives (0: split by scene only).
    val_area: float = 0.0
    #: Write the dataset as real nuScenes of this map (``boston-seaport``, ...) holds it: its location
    #: name, origin and OSM drift, the official scene names of the version's splits (v1.0-mini or
    #: v1.0-trainval), no holo/ sidecars, and the SD map as osm/<location>.osm (data.osm_dir).
    nuscenes_location: str | None = None
    #: Width (m) of the strip between the train and validation areas that no drive enters.
    area_gap_m: float = 300.0

    def __post_init__(self) -> None:
        w, h = self.resolution
        if not 0.0 <= self.val_fraction <= 1.0:
            raise InputError(f"validation fraction must be in [0, 1], got {self.val_fraction}")
        if not 0.0 <= self.val_area < 1.0:
            raise InputError(f"validation area fraction must be in [0, 1), got {self.val_area}")
        if self.area_gap_m < 0:
            raise InputError(f"area gap must be >= 0 m, got {self.area_gap_m}")
        if w <= 0 or h <= 0:
            raise InputError(f"image size must be positive, got {w}x{h}")
        if not (MIN_IMAGE_SIZE[0] <= w <= MAX_IMAGE_SIDE and MIN_IMAGE_SIZE[1] <= h <= MAX_IMAGE_SIDE):
            raise InputError(
                f"image size {w}x{h} is outside {MIN_IMAGE_SIZE[0]}x{MIN_IMAGE_SIZE[1]} .. "
                f"{MAX_IMAGE_SIDE}x{MAX_IMAGE_SIDE} (smaller images hold nothing to localize with)"
            )
        if self.seed < 0:
            raise InputError(f"seed must be >= 0, got {self.seed}")
        if self.nuscenes_location is not None:
            from holo.osm.align import NUSCENES_ORIGINS

            if self.nuscenes_location not in NUSCENES_ORIGINS:
                raise InputError(
                    f"unknown nuScenes location {self.nuscenes_location!r}; known: {', '.join(NUSCENES_ORIGINS)}"
                )
            official_scene_names(self.version, self.scenes - val_scenes(self), val_scenes(self))
        if self.scenes <= 0:
            raise InputError(f"number of scenes must be positive, got {self.scenes}")
        if not re.fullmatch(r"[A-Za-z0-9._-]+", self.version):
            raise InputError(f"version '{self.version}' must be a plain folder name")
        unknown = set(self.conditions) - set(CONDITIONS)
        if unknown or not self.conditions:
            raise InputError(
                f"unknown lighting conditions {sorted(unknown)}; expected some of {list(CONDITIONS)}"
            )


def _location_name(name: str) -> str:
    loc = re.sub(r"[^a-z0-9]+", "-", name.lower()).strip("-")
    return loc or "world"


def _scene_rng(seed: int, *keys: int) -> np.random.Generator:
    return np.random.default_rng(np.random.SeedSequence([seed, *keys]))


def _encode(ext: str, img: np.ndarray, params: list[int]) -> bytes:
    ok, buf = cv2.imencode(ext, np.ascontiguousarray(img), params)
    if not ok:
        raise RuntimeError(f"OpenCV could not encode a {img.shape} image as {ext}")
    return buf.tobytes()


def _annotate(
    tables: NuScenesTables,
    sample: dict,
    frame,
    cams,
    pose: np.ndarray,
    parked: np.ndarray,
    others: np.ndarray,
    scene: int,
    radius: float,
) -> None:
    """Boxes of the parked and moving cars within ``radius`` whose silhouette reaches a camera."""
    cars = np.concatenate([parked, others]).reshape(-1, 3)
    ids = np.arange(len(cars))  # the renderer's car ids: parked first, then the traffic
    near = np.hypot(cars[:, 0] - pose[0], cars[:, 1] - pose[1]) <= radius
    vis, sil = car_visibility(frame.car, cams, pose, cars[near], ids[near])
    for j, v, si in zip(np.flatnonzero(near), vis, sil, strict=True):
        if si == 0:
            continue
        parked_car = j < len(parked)
        key = (scene, "parked" if parked_car else "moving", int(j))
        tables.add_car(
            sample,
            key,
            cars[j],
            CAR_SIZE,
            visibility_level(v / si),
            "vehicle.parked" if parked_car else "vehicle.moving",
        )


def ego_body_poses(poses: np.ndarray) -> np.ndarray:
    """Centres (x, y, yaw) of the ego's body: the ego frame's origin is the rear axle, not the centre."""
    return (
        poses
        + np.c_[
            EGO_CENTRE_AHEAD_M * np.cos(poses[:, 2]),
            EGO_CENTRE_AHEAD_M * np.sin(poses[:, 2]),
            0 * poses[:, 2],
        ]
    )


def _traffic(
    world: World, ego: Trajectory, n: int, cfg: DriveConfig, rng: np.random.Generator
) -> list[Trajectory]:
    """Up to ``n`` cars driving near the ego; a car that would ever touch the ego is redrawn."""
    ego_boxes = shapely.buffer(car_footprints(ego_body_poses(ego.poses)), 1.0)
    cars: list[Trajectory] = []
    for _ in range(4 * n):
        if len(cars) == n:
            break
        try:
            car = drive(world, rng, cfg, near=ego.xy[0], near_radius=120.0)
        except InputError:
            break
        if not shapely.intersects(ego_boxes, car_footprints(car.poses)).any():
            cars.append(car)
    return cars


def official_scene_names(version: str, n_train: int, n_val: int) -> list[str]:
    """The first ``n_train`` training and ``n_val`` validation scene names of a real nuScenes version's
    official splits (``create_splits_scenes``), so that a dataset written with them is split as real data."""
    from nuscenes.utils.splits import create_splits_scenes

    if version not in ("v1.0-mini", "v1.0-trainval"):
        raise InputError(
            f"a nuScenes-layout dataset needs version v1.0-mini or v1.0-trainval, got {version!r}"
        )
    splits = create_splits_scenes()
    train, val = (
        (splits["mini_train"], splits["mini_val"])
        if version == "v1.0-mini"
        else (splits["train"], splits["val"])
    )
    if n_train > len(train) or n_val > len(val):
        raise InputError(
            f"{version} has {len(train)} training and {len(val)} validation scenes; asked for {n_train} and {n_val}"
        )
    return list(train[:n_train]) + list(val[:n_val])


def val_scenes(cfg: SynthConfig) -> int:
    """Number of validation scenes: at least one and one training scene left, unless all are asked for."""
    if cfg.val_fraction == 1.0:
        return cfg.scenes
    return min(cfg.scenes - 1, max(1 if cfg.scenes > 1 else 0, round(cfg.val_fraction * cfg.scenes)))


def split_areas(world: World, cfg: SynthConfig) -> dict[str, shapely.Polygon] | None:
    """Train (south) and validation (north) drive areas separated by ``cfg.area_gap_m``, or None."""
    if cfg.val_area == 0.0:
        return None
    x0, y0, x1, y1 = world.bounds
    y_split = y1 - cfg.val_area * (y1 - y0)
    half = cfg.area_gap_m / 2
    if not (y0 < y_split - half and y_split + half < y1):
        raise InputError(
            f"a {cfg.area_gap_m:g} m gap does not fit between the areas of a world {y1 - y0:.0f} m tall "
            f"(validation area {cfg.val_area:g})"
        )
    return {
        "train": shapely.box(x0, y0, x1, y_split - half),
        "val": shapely.box(x0, y_split + half, x1, y1),
    }


#: JPEG bytes per image pixel of holo's renders at quality 90 (0.16 measured on a 6-scene procedural
#: render at 800x450), with headroom for richer scenes, and per file (headers: small images); tables
#: and sidecars add little.
JPEG_BYTES_PER_PIXEL = 0.25
JPEG_BYTES_PER_FILE = 2048


def estimated_bytes(cfg: SynthConfig, n_cameras: int) -> int:
    """About how much disk a dataset of ``cfg`` takes: its keyframes' images (an upper estimate)."""
    keyframes = cfg.scenes * (round(cfg.drive.duration_s * cfg.drive.keyframe_hz) + 1)
    width, height = cfg.resolution
    return int(keyframes * n_cameras * (width * height * JPEG_BYTES_PER_PIXEL + JPEG_BYTES_PER_FILE))


def check_disk(out: Path, cfg: SynthConfig, n_cameras: int, progress: bool = True) -> None:
    """Say how much the run will write and refuse it, before any work, where the disk lacks the room."""
    need = estimated_bytes(cfg, n_cameras)
    where = nearest_existing(out)
    free = shutil.disk_usage(where).free
    size = lambda n: f"{n / 1e9:.1f} GB" if n >= 1e9 else f"{n / 1e6:.1f} MB"  # noqa: E731
    if need > free:
        raise InputError(
            f"{cfg.scenes} scenes need about {size(need)} of images, {where} has {size(free)} free"
        )
    if progress:
        log.info(f"holo synth: {cfg.scenes} scenes, about {size(need)} of images")


def generate(
    out: str | Path,
    world: World,
    origin: tuple[float, float],
    location: str,
    cfg: SynthConfig,
    overwrite: bool = False,
    world_info: dict | None = None,
    progress: bool = True,
    av2: AV2Layout | None = None,
) -> Path:
    """Render ``cfg.scenes`` drives through ``world`` and write them as a nuScenes dataroot at ``out``,
    or with ``av2`` as an Argoverse 2 sensor-dataset root (``holo.synth.av2_writer``; same drives)."""
    out = Path(out)
    real = cfg.nuscenes_location
    if av2 is not None and real is not None:
        raise InputError("a dataset is written either as nuScenes of a location or as Argoverse 2, not both")
    if real is not None:
        from holo.osm.align import NUSCENES_ORIGINS

        location, origin = real, NUSCENES_ORIGINS[real]
    location = _location_name(location)
    x0w, y0w, x1w, y1w = world.bounds
    if x0w < cfg.view_margin_m / 10 or y0w < cfg.view_margin_m / 10:
        raise ValueError(
            f"the world must lie north-east of its origin (nuScenes map frames are non-negative), bounds {world.bounds}"
        )
    canvas = (float(np.ceil(x1w + 50.0)), float(np.ceil(y1w + 50.0)))
    width, height = cfg.resolution
    cams = nuscenes_rig(width, height)
    tokens = Tokens(_scene_rng(cfg.seed, 0))
    n_val = val_scenes(cfg)
    areas = split_areas(world, cfg)

    check_disk(out, cfg, 6 if av2 is None else 7, progress)
    drives, traffic, lights = [], [], []
    for i in progress_bar(range(cfg.scenes), desc="holo synth: drives", unit="scene", disable=not progress):
        rng = _scene_rng(cfg.seed, 1, i)
        region = None if areas is None else areas["val" if i >= cfg.scenes - n_val else "train"]
        ego = drive(world, rng, cfg.drive, region=region)
        drives.append(ego)
        traffic.append(_traffic(world, ego, cfg.traffic_per_scene, cfg.drive, rng))
        cond = (
            cfg.conditions[int(rng.integers(len(cfg.conditions)))]
            if len(cfg.conditions) > 1
            else cfg.conditions[0]
        )
        lights.append(sample_lighting(rng, cond))
    # Parked cars must leave every ego drive free (the cameras sit inside the ego's own footprint).
    parked = world.parked_cars
    if len(parked):
        path = shapely.union_all([shapely.LineString(d.xy).buffer(2.0) for d in drives])
        shapely.prepare(path)
        parked = parked[~shapely.intersects(path, car_footprints(parked))]
    if av2 is not None:
        from holo.synth.av2_writer import write_av2

        return write_av2(
            out, world, drives, traffic, lights, parked, cfg, av2, n_val, overwrite, world_info, progress
        )
    renderer = Renderer(world, cams, parked, cfg.seed)

    with staged_directory(out, overwrite) as stage:
        tables = NuScenesTables(tokens, cams)
        names = []
        scene_names = (
            official_scene_names(cfg.version, cfg.scenes - n_val, n_val)
            if real
            else [f"scene-{i + 1:04d}" for i in range(cfg.scenes)]
        )
        bar = progress_bar(
            total=sum(len(d.t) for d in drives), desc="holo synth", unit="sample", disable=not progress
        )
        for i, (ego, cars, light) in enumerate(zip(drives, traffic, lights, strict=True)):
            name = scene_names[i]
            names.append(name)
            log = tables.add_log(location, f"holo-{location}-{cfg.seed}-{i + 1:04d}", "2026-01-01-00-00-00")
            scene = tables.add_scene(name, log, f"holo synthetic, {light.condition}, {len(cars)} moving cars")
            x0, y0 = ego.xy.min(0) - cfg.view_margin_m
            x1, y1 = ego.xy.max(0) + cfg.view_margin_m
            ground = ground_raster(world, (x0, y0, x1, y1), cfg.ground_mpp)
            paint = np.arange(len(cars))
            prev = dict.fromkeys(c.channel for c in cams)
            t0 = 1_700_000_000_000_000 + i * 3_600_000_000
            for k, pose in enumerate(ego.poses):
                sample = tables.add_sample(scene, t0 + round(ego.t[k] * 1e6))
                others = np.array([c.poses[k] for c in cars]).reshape(-1, 3)
                frame = renderer.render(pose, others, paint, light, ground, _scene_rng(cfg.seed, 2, i, k))
                _annotate(tables, sample, frame, cams, pose, parked, others, i, cfg.annotate_radius_m)
                for c, cam in enumerate(cams):
                    fname = f"samples/{cam.channel}/{name}__{cam.channel}__{sample['timestamp']}.jpg"
                    jpg = _encode(
                        ".jpg", frame.rgb[c][..., ::-1], [cv2.IMWRITE_JPEG_QUALITY, cfg.jpeg_quality]
                    )
                    write_bytes(stage / fname, jpg)
                    sd = tables.add_sample_data(
                        sample, cam.channel, pose, fname, (width, height), prev[cam.channel]
                    )
                    prev[cam.channel] = sd
                    if not real:
                        png = _encode(".png", frame.semantic[c], [])
                        write_bytes(stage / synth_layout.semantic_path(cam.channel, sd["token"]), png)
                bar.update()
        bar.close()
        tables.write(stage / cfg.version)
        write_json(
            stage / "maps" / "expansion" / f"{location}.json", MapExpansion(tokens).build(world, canvas)
        )
        write_bytes(
            stage / "maps" / "basemap" / f"{location}.png", _encode(".png", basemap(world, canvas), [])
        )
        if real:
            # As a user holds real nuScenes: OSM beside the tables, offset by the city's OSM drift
            # (which the reader corrects), and no holo/ sidecars (the adapter reads it as real data).
            from holo.osm.align import resolve_origin

            sd_path = stage / "osm" / f"{location}.osm"
            write_sdmap(world, resolve_origin(real), sd_path, cfg.error_model, _scene_rng(cfg.seed, 3))
        else:
            sd_rel = synth_layout.sdmap_path(location)
            errors = write_sdmap(world, origin, stage / sd_rel, cfg.error_model, _scene_rng(cfg.seed, 3))
            # The true world's roads and buildings, error-free: the oracle BEV and true-world building
            # targets come from it (the SD map above is what a localizer is given).
            truth_rel = synth_layout.truth_path(location)
            write_sdmap(world, origin, stage / truth_rel, TRUE_WORLD, _scene_rng(cfg.seed, 4))
            write_json(
                stage / synth_layout.SPLITS,
                {"train": names[: len(names) - n_val], "val": names[len(names) - n_val :]},
            )
            cfg_json = asdict(cfg)
            write_json(
                stage / synth_layout.META,
                {
                    "generator": synth_layout.GENERATOR,
                    "layout_version": synth_layout.LAYOUT_VERSION,
                    "version": cfg.version,
                    "seed": cfg.seed,
                    "settings": cfg_json,
                    "classes": CLASSES,
                    "locations": {
                        location: {
                            "origin": [origin[0], origin[1]],
                            "sdmap": sd_rel.as_posix(),
                            "truth": truth_rel.as_posix(),
                            "error_model": errors,
                            "world": world_info or {},
                        }
                    },
                    "areas": {k: list(a.bounds) for k, a in (areas or {}).items()},
                    "scenes": {
                        n: {"lighting": lt.to_json(), "moving_cars": len(c)}
                        for n, lt, c in zip(names, lights, traffic, strict=True)
                    },
                },
            )
    return out
