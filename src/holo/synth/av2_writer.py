"""Writing the drives of ``holo synth`` in the Argoverse 2 sensor-dataset layout (``--format av2``).

The world is placed in the city frame of one of AV2's six cities: world metres are read as UTM
easting/northing minus the city origin's (``holo.osm.resolve_origin(CITY)``), and the SD map is written
in WGS84 through that alignment's inverse, so that reading it with ``resolve_origin(CITY)`` gives the
world back. Per drive (a "log")::

    DIR/<train|val>/<log_id>/city_SE3_egovehicle.feather         one pose per keyframe
    DIR/<train|val>/<log_id>/calibration/egovehicle_SE3_sensor.feather, intrinsics.feather
    DIR/<train|val>/<log_id>/sensors/cameras/<ring camera>/<timestamp_ns>.jpg
    DIR/<train|val>/<log_id>/map/log_map_archive_<log_id>____<CITY>_city_0.json   drivable areas
    DIR/osm/<CITY>.osm                                           the SD map (data.osm_dir)
    DIR/holo/truth/<CITY>.osm                                    the true world, error-free
    DIR/holo/meta.json                                           generator, settings, SD-map errors

Real AV2 has neither ``holo/`` file; ``AV2Adapter`` reads them where present, as the nuScenes adapter
reads a synthetic dataset's: the SD map's recorded constant drift is subtracted (``data.sdmap_drift``)
and the building target comes from the true world.

What differs from real AV2: keyframes only (the drive's 2 Hz, not 20 Hz), every camera of a keyframe at
the same timestamp, no lidar, no annotations.feather, no ground-height or raster map files, vector maps
with drivable areas only (no lane segments or crossings), and the flat ground at city z = 0.
"""

from __future__ import annotations

import json
import uuid
from dataclasses import asdict, dataclass, replace
from pathlib import Path

import cv2
import numpy as np
import shapely

from holo.data import synth_layout
from holo.data.av2 import EXTRINSICS_FILE, INTRINSICS_FILE, POSES_FILE, require_pyarrow
from holo.errors import InputError
from holo.log import progress_bar
from holo.osm.align import AV2_ORIGINS, resolve_origin
from holo.synth.nuscenes_writer import staged_directory, write_bytes, write_json, yaw_quaternion
from holo.synth.render import Renderer, ground_raster
from holo.synth.rig import Camera, av2_rig
from holo.synth.sdmap import TRUE_WORLD, write_sdmap
from holo.synth.trajectory import Trajectory
from holo.synth.world import World

#: Height (m) of AV2's egovehicle origin, the rear axle's centre, above the ground: about a wheel's
#: radius (an approximation; AV2 cuboids of objects on the road have their bottoms ~0.35 m below it).
EGO_ORIGIN_HEIGHT_M = 0.33
#: First log's first timestamp (ns): AV2 timestamps are of that magnitude (GPS-epoch nanoseconds).
T0_NS = 315_968_000_000_000_000
LOG_INTERVAL_NS = 3_600_000_000_000
#: Map id in the vector-map file names (real logs carry a map number there).
MAP_ID = 0


@dataclass(frozen=True)
class AV2Layout:
    """How ``holo synth --format av2`` lays the dataset out: the AV2 city whose frame holds the world."""

    city: str = "PIT"

    def __post_init__(self) -> None:
        if self.city not in AV2_ORIGINS:
            raise InputError(f"unknown Argoverse 2 city {self.city!r}; known: {', '.join(AV2_ORIGINS)}")


def hole_free(geom: shapely.Geometry) -> list[shapely.Polygon]:
    """The polygons of ``geom`` cut into pieces without holes (AV2 drivable areas are simple rings):
    a polygon with a hole is split by the vertical line through a point inside that hole."""
    out: list[shapely.Polygon] = []
    stack = [g for g in shapely.get_parts(geom) if isinstance(g, shapely.Polygon) and not g.is_empty]
    while stack:
        poly = stack.pop()
        if not poly.interiors:
            out.append(poly)
            continue
        x = shapely.Polygon(poly.interiors[0]).representative_point().x
        x0, y0, x1, y1 = poly.bounds
        for half in (shapely.box(x0 - 1, y0 - 1, x, y1 + 1), shapely.box(x, y0 - 1, x1 + 1, y1 + 1)):
            piece = shapely.intersection(poly, half)
            stack.extend(
                g for g in shapely.get_parts(piece) if isinstance(g, shapely.Polygon) and g.area > 1e-6
            )
    return out


def log_map(world: World, bbox: tuple[float, float, float, float]) -> dict:
    """The vector map of one log: the true drivable area within ``bbox``, as AV2 ``drivable_areas``."""
    areas = {}
    for i, poly in enumerate(hole_free(shapely.clip_by_rect(world.drivable, *bbox)), start=1):
        ring = np.asarray(shapely.geometry.polygon.orient(poly).exterior.coords)[:-1]
        areas[str(i)] = {
            "id": i,
            "area_boundary": [{"x": round(float(x), 3), "y": round(float(y), 3), "z": 0.0} for x, y in ring],
        }
    return {"drivable_areas": areas, "lane_segments": {}, "pedestrian_crossings": {}}


def _feather(columns: dict[str, list | np.ndarray]) -> bytes:
    import pyarrow as pa
    from pyarrow import feather

    sink = pa.BufferOutputStream()
    feather.write_feather(pa.table(columns), sink, compression="uncompressed")
    return sink.getvalue().to_pybytes()


def _jpeg(rgb: np.ndarray, quality: int) -> bytes:
    ok, buf = cv2.imencode(".jpg", np.ascontiguousarray(rgb[..., ::-1]), [cv2.IMWRITE_JPEG_QUALITY, quality])
    if not ok:
        raise RuntimeError(f"OpenCV could not encode a {rgb.shape} image as JPEG")
    return buf.tobytes()


def _rng(seed: int, *keys: int) -> np.random.Generator:
    return np.random.default_rng(np.random.SeedSequence([seed, *keys]))


def calibration_tables(cams: list[Camera]) -> tuple[bytes, bytes]:
    """(egovehicle_SE3_sensor.feather, intrinsics.feather) of the rig, as AV2 writes them."""
    names = [c.channel for c in cams]
    q = np.array([c.rotation_wxyz for c in cams], dtype=np.float64)
    t = np.array([c.translation for c in cams], dtype=np.float64)
    ext = _feather(
        {
            "sensor_name": names,
            **{k: q[:, i] for i, k in enumerate(("qw", "qx", "qy", "qz"))},
            **{k: t[:, i] for i, k in enumerate(("tx_m", "ty_m", "tz_m"))},
        }
    )
    k = np.array([c.intrinsic for c in cams], dtype=np.float64)
    zeros = np.zeros(len(cams))
    intr = _feather(
        {
            "sensor_name": names,
            "fx_px": k[:, 0, 0],
            "fy_px": k[:, 1, 1],
            "cx_px": k[:, 0, 2],
            "cy_px": k[:, 1, 2],
            # Rendered images are ideal pinhole images: no distortion to describe.
            "k1": zeros,
            "k2": zeros,
            "k3": zeros,
            "height_px": np.array([c.height for c in cams], dtype=np.int64),
            "width_px": np.array([c.width for c in cams], dtype=np.int64),
        }
    )
    return ext, intr


def write_av2(
    out: Path,
    world: World,
    drives: list[Trajectory],
    traffic: list[list[Trajectory]],
    lights: list,
    parked: np.ndarray,
    cfg,
    layout: AV2Layout,
    n_val: int,
    overwrite: bool = False,
    world_info: dict | None = None,
    progress: bool = True,
) -> Path:
    """Render ``drives`` (with their traffic and lighting, drawn by ``holo.synth.generate``) through the AV2
    ring cameras and write them as an AV2 sensor-dataset root at ``out``; the last ``n_val`` go to val/."""
    require_pyarrow()
    city = layout.city
    cams = av2_rig(*cfg.resolution)
    # The renderer's ego origin lies on the ground; AV2's (the written one) EGO_ORIGIN_HEIGHT_M above it.
    lift = np.array([0.0, 0.0, EGO_ORIGIN_HEIGHT_M])
    render_cams = [replace(c, translation=c.translation + lift) for c in cams]
    # One renderer per image size (the portrait ring_front_center and the landscape rest).
    groups: dict[tuple[int, int], list[int]] = {}
    for i, c in enumerate(cams):
        groups.setdefault((c.width, c.height), []).append(i)
    renderers = [
        (idx, Renderer(world, [render_cams[i] for i in idx], parked, cfg.seed)) for idx in groups.values()
    ]
    id_rng = _rng(cfg.seed, 5)
    log_ids = [str(uuid.UUID(bytes=id_rng.bytes(16))) for _ in drives]
    splits = ["val" if i >= len(drives) - n_val else "train" for i in range(len(drives))]
    ext, intr = calibration_tables(cams)

    with staged_directory(out, overwrite) as stage:
        bar = progress_bar(
            total=sum(len(d.t) for d in drives), desc="holo synth", unit="sample", disable=not progress
        )
        for i, (ego, cars, light) in enumerate(zip(drives, traffic, lights, strict=True)):
            log_dir = stage / splits[i] / log_ids[i]
            x0, y0 = ego.xy.min(0) - cfg.view_margin_m
            x1, y1 = ego.xy.max(0) + cfg.view_margin_m
            ground = ground_raster(world, (x0, y0, x1, y1), cfg.ground_mpp)
            paint = np.arange(len(cars))
            stamps = T0_NS + i * LOG_INTERVAL_NS + np.round(ego.t * 1e9).astype(np.int64)
            for k, pose in enumerate(ego.poses):
                others = np.array([c.poses[k] for c in cars]).reshape(-1, 3)
                for g, (idx, renderer) in enumerate(renderers):
                    frame = renderer.render(pose, others, paint, light, ground, _rng(cfg.seed, 2, i, k, g))
                    for j, c in enumerate(idx):
                        path = log_dir / "sensors" / "cameras" / cams[c].channel / f"{stamps[k]}.jpg"
                        write_bytes(path, _jpeg(frame.rgb[j], cfg.jpeg_quality))
                bar.update()
            q = np.array([yaw_quaternion(float(y)) for y in ego.yaw])
            poses = {
                "timestamp_ns": stamps,
                **{name: q[:, c] for c, name in enumerate(("qw", "qx", "qy", "qz"))},
                "tx_m": ego.xy[:, 0].astype(np.float64),
                "ty_m": ego.xy[:, 1].astype(np.float64),
                "tz_m": np.full(len(stamps), EGO_ORIGIN_HEIGHT_M),
            }
            write_bytes(log_dir / POSES_FILE, _feather(poses))
            write_bytes(log_dir / EXTRINSICS_FILE, ext)
            write_bytes(log_dir / INTRINSICS_FILE, intr)
            name = f"log_map_archive_{log_ids[i]}____{city}_city_{MAP_ID}.json"
            write_bytes(log_dir / "map" / name, json.dumps(log_map(world, (x0, y0, x1, y1))).encode())
        bar.close()
        errors = write_sdmap(
            world, resolve_origin(city), stage / "osm" / f"{city}.osm", cfg.error_model, _rng(cfg.seed, 3)
        )
        truth = synth_layout.truth_path(city)
        write_sdmap(world, resolve_origin(city), stage / truth, TRUE_WORLD, _rng(cfg.seed, 4))
        write_json(
            stage / synth_layout.META,
            {
                "generator": synth_layout.GENERATOR,
                "layout_version": synth_layout.LAYOUT_VERSION,
                "layout": "av2",
                "seed": cfg.seed,
                "settings": asdict(cfg),
                "city": city,
                "origin": list(AV2_ORIGINS[city]),
                "sdmap": f"osm/{city}.osm",
                "truth": truth.as_posix(),
                "error_model": errors,
                "world": world_info or {},
                "ego_origin_height_m": EGO_ORIGIN_HEIGHT_M,
                "logs": {
                    lid: {"split": s, "lighting": lt.to_json(), "moving_cars": len(c)}
                    for lid, s, lt, c in zip(log_ids, splits, lights, traffic, strict=True)
                },
            },
        )
    return Path(out)
