"""Writing a nuScenes dataroot: the devkit's tables, the map expansion, and an atomic output directory.

Tables follow the nuScenes schema (v1.0) closely enough for ``nuscenes.nuscenes.NuScenes`` and
``nuscenes.map_expansion.map_api.NuScenesMap`` (map expansion version 1.3) to load them. Tokens are
32 hex digits drawn from a seeded generator, so the same seed writes the same bytes.
"""

from __future__ import annotations

import contextlib
import json
import os
import shutil
from collections.abc import Iterator
from pathlib import Path

import numpy as np
import shapely

from holo.data import synth_layout
from holo.errors import InputError
from holo.files import atomic_path, exclusive_lock
from holo.synth.render import fill_geometry
from holo.synth.rig import Camera
from holo.synth.world import World, lane_count

#: Sample-annotation visibility levels of nuScenes.
_VISIBILITY = [("1", "v0-40"), ("2", "v40-60"), ("3", "v60-80"), ("4", "v80-100")]

MAP_POLYGON_LAYERS = (
    "drivable_area",
    "road_segment",
    "road_block",
    "lane",
    "ped_crossing",
    "walkway",
    "stop_line",
    "carpark_area",
)
MAP_LINE_LAYERS = ("road_divider", "lane_divider", "traffic_light")


#: Grid (m) the map-expansion coordinates are snapped to.
MAP_GRID_M = 1e-3


class Tokens:
    """Deterministic nuScenes-style tokens (32 hex digits)."""

    def __init__(self, rng: np.random.Generator) -> None:
        self.rng = rng

    def __call__(self) -> str:
        return self.rng.bytes(16).hex()


def yaw_quaternion(yaw: float) -> list[float]:
    """[w, x, y, z] of a rotation by ``yaw`` about +z."""
    return [float(np.cos(yaw / 2)), 0.0, 0.0, float(np.sin(yaw / 2))]


def write_json(path: Path, obj: object) -> None:
    """Write JSON atomically (temp file in the same folder, then rename)."""
    with atomic_path(path) as tmp:
        tmp.write_text(json.dumps(obj, indent=1, sort_keys=False))


def write_bytes(path: Path, data: bytes) -> None:
    with atomic_path(path) as tmp:
        tmp.write_bytes(data)


#: A folder holding this file was written by holo (``--overwrite`` replaces nothing else).
DATASET_MARKER = synth_layout.META


def _pid_alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True
    return True


def remove_stale_stages(out: Path) -> list[Path]:
    """Remove the staging folders (``.NAME.partial-PID``, ``.NAME.old-PID``) of killed runs."""
    removed = []
    for p in out.parent.glob(f".{out.name}.*-*"):
        kind, _, pid = p.name[len(out.name) + 2 :].rpartition("-")
        if kind in ("partial", "old") and pid.isdigit() and not _pid_alive(int(pid)) and p.is_dir():
            shutil.rmtree(p, ignore_errors=True)
            removed.append(p)
    return removed


def _check_target(out: Path, overwrite: bool, when: str = "") -> None:
    """Refuse an ``out`` that a run must not replace (``when``: a note for the message)."""
    if out.is_symlink():
        raise InputError(
            f"output path {out}{when} is a symbolic link (to {os.readlink(out)}): give the folder itself"
        )
    if out.exists() and not overwrite:
        raise InputError(f"output directory {out}{when} already exists (pass --overwrite to replace it)")
    if out.exists() and not out.is_dir():
        raise InputError(f"output path {out}{when} exists and is not a directory")
    if out.exists() and any(out.iterdir()) and not (out / DATASET_MARKER).is_file():
        raise InputError(
            f"--overwrite: {out}{when} is not a holo dataset (no {DATASET_MARKER}): refusing to delete it"
        )


@contextlib.contextmanager
def staged_directory(out: Path, overwrite: bool) -> Iterator[Path]:
    """Yield a hidden staging folder beside ``out``; it becomes ``out`` only if the block completes.

    An interrupted or failed run removes the staging folder, so ``out`` is either absent, the previous
    dataset (with ``overwrite``) or a complete new one. ``overwrite`` replaces only an empty folder or
    a holo dataset, checked again before the swap (a folder made at ``out`` during the run is kept); a
    symbolic link is refused. One run at a time writes a given ``out`` (a lock file beside it), and
    staging folders left by killed runs are removed first.
    """
    out = Path(out).absolute()
    cwd = Path.cwd().resolve()
    if out.resolve() == cwd or out.resolve() in cwd.parents:
        raise InputError(
            f"output directory {out} is the current directory or contains it: choose a new folder"
        )
    _check_target(out, overwrite)
    out.parent.mkdir(parents=True, exist_ok=True)
    busy = f"another holo synth is writing {out} (lock {out.parent / f'.{out.name}.lock'})"
    with exclusive_lock(out.parent / f".{out.name}.lock", busy, remove=True):
        remove_stale_stages(out)
        stage = out.parent / f".{out.name}.partial-{os.getpid()}"
        old = out.parent / f".{out.name}.old-{os.getpid()}"
        if stage.exists():
            shutil.rmtree(stage)
        stage.mkdir()
        try:
            yield stage
            _check_target(out, overwrite, " (made while this run rendered; nothing was written)")
            if out.exists():
                os.replace(out, old)
            try:
                os.replace(stage, out)
            except OSError:
                if old.exists():
                    os.replace(old, out)  # put the previous dataset back
                raise
        except OSError as exc:
            shutil.rmtree(stage, ignore_errors=True)
            raise InputError(f"cannot write the dataset to {out}: {exc.strerror or exc}") from exc
        except BaseException:
            shutil.rmtree(stage, ignore_errors=True)
            raise
        if old.exists():
            shutil.rmtree(old)


class MapExpansion:
    """Builds a map-expansion (v1.3) JSON of the true world's HD layers."""

    def __init__(self, tokens: Tokens) -> None:
        self.tok = tokens
        self.layers: dict[str, list] = {
            k: []
            for k in ("polygon", "line", "node", *MAP_POLYGON_LAYERS, *MAP_LINE_LAYERS, "lane_connector")
        }

    def _nodes(self, coords: np.ndarray) -> list[str]:
        out = []
        for x, y in np.asarray(coords)[:, :2]:
            t = self.tok()
            self.layers["node"].append({"token": t, "x": round(float(x), 3), "y": round(float(y), 3)})
            out.append(t)
        return out

    def polygon(self, poly: shapely.Polygon) -> str:
        poly = shapely.geometry.polygon.orient(poly)
        t = self.tok()
        self.layers["polygon"].append(
            {
                "token": t,
                "exterior_node_tokens": self._nodes(np.asarray(poly.exterior.coords)[:-1]),
                "holes": [{"node_tokens": self._nodes(np.asarray(h.coords)[:-1])} for h in poly.interiors],
            }
        )
        return t

    def polygons(self, geom: shapely.Geometry) -> list[str]:
        """Write the polygons of ``geom`` snapped to a 1 mm grid, which keeps them valid as written."""
        geom = shapely.set_precision(geom, MAP_GRID_M)
        return [
            self.polygon(g) for g in getattr(geom, "geoms", [geom]) if g.geom_type == "Polygon" and g.area > 0
        ]

    def build(self, world: World, canvas_edge: tuple[float, float]) -> dict:
        da = self.tok()
        self.layers["drivable_area"].append({"token": da, "polygon_tokens": self.polygons(world.drivable)})
        for poly in world.road_polygons:
            for pt in self.polygons(shapely.difference(poly, world.junctions)):
                self.layers["road_segment"].append(
                    {
                        "token": self.tok(),
                        "polygon_token": pt,
                        "is_intersection": False,
                        "drivable_area_token": da,
                    }
                )
        for pt in self.polygons(shapely.intersection(world.junctions, world.drivable)):
            self.layers["road_segment"].append(
                {"token": self.tok(), "polygon_token": pt, "is_intersection": True, "drivable_area_token": da}
            )
        cfg = world.config
        for road, width, poly in zip(world.roads, world.road_width, world.road_polygons, strict=True):
            n = lane_count(road, width, cfg)
            lw = width / n
            for k in range(n):
                off = -width / 2 + (k + 0.5) * lw
                centre = shapely.offset_curve(road.line, off) if abs(off) > 1e-6 else road.line
                lane = shapely.intersection(shapely.buffer(centre, lw / 2, cap_style="flat"), poly)
                lane = shapely.difference(lane, world.junctions)
                for pt in self.polygons(lane):
                    self.layers["lane"].append(
                        {
                            "token": self.tok(),
                            "polygon_token": pt,
                            "lane_type": "CAR",
                            "from_edge_line_token": None,
                            "to_edge_line_token": None,
                            "left_lane_divider_segments": [],
                            "right_lane_divider_segments": [],
                        }
                    )
        return {
            "version": "1.3",
            **self.layers,
            "arcline_path_3": {},
            "connectivity": {},
            "canvas_edge": [float(canvas_edge[0]), float(canvas_edge[1])],
        }


def basemap(world: World, canvas_edge: tuple[float, float], mpp: float = 0.1) -> np.ndarray:
    """The devkit's semantic prior: drivable area 255 on 0, north-up, origin at the bottom-left, 0.1 m/px."""
    w, h = round(canvas_edge[0] / mpp), round(canvas_edge[1] / mpp)
    img = np.zeros((h, w), np.uint8)
    fill_geometry(img, world.drivable, 255, 0.0, h * mpp, mpp)
    return img


class NuScenesTables:
    """Accumulates the records of the devkit's tables for one dataset."""

    def __init__(self, tokens: Tokens, cameras: list[Camera]) -> None:
        self.tok = tokens
        self.t: dict[str, list[dict]] = {
            k: []
            for k in (
                "attribute",
                "calibrated_sensor",
                "category",
                "ego_pose",
                "instance",
                "log",
                "map",
                "sample",
                "sample_annotation",
                "sample_data",
                "scene",
                "sensor",
                "visibility",
            )
        }
        self.car_category = self.tok()
        self.t["category"].append(
            {
                "token": self.car_category,
                "name": "vehicle.car",
                "description": "Vehicle designed primarily for personal use.",
                "index": 0,
            }
        )
        self.attributes = {name: self.tok() for name in ("vehicle.moving", "vehicle.parked")}
        self.t["attribute"] = [
            {"token": t, "name": n, "description": n.split(".")[1]} for n, t in self.attributes.items()
        ]
        self.instances: dict[object, dict] = {}
        self._last_ann: dict[object, dict] = {}
        self.t["visibility"] = [
            {"token": t, "level": lv, "description": f"visibility of whole object is {lv}"}
            for t, lv in _VISIBILITY
        ]
        self.calib: dict[str, str] = {}
        for cam in cameras:
            st, ct = self.tok(), self.tok()
            self.t["sensor"].append({"token": st, "channel": cam.channel, "modality": "camera"})
            self.t["calibrated_sensor"].append(
                {
                    "token": ct,
                    "sensor_token": st,
                    "translation": [float(v) for v in cam.translation],
                    "rotation": [float(v) for v in cam.rotation_wxyz],
                    "camera_intrinsic": np.round(cam.intrinsic, 9).tolist(),
                }
            )
            self.calib[cam.channel] = ct
        self.map_logs: dict[str, list[str]] = {}

    def add_log(self, location: str, logfile: str, date: str) -> str:
        t = self.tok()
        self.t["log"].append(
            {
                "token": t,
                "logfile": logfile,
                "vehicle": "holo-synth",
                "date_captured": date,
                "location": location,
            }
        )
        self.map_logs.setdefault(location, []).append(t)
        return t

    def add_scene(self, name: str, log_token: str, description: str) -> dict:
        rec = {
            "token": self.tok(),
            "log_token": log_token,
            "nbr_samples": 0,
            "first_sample_token": "",
            "last_sample_token": "",
            "name": name,
            "description": description,
        }
        self.t["scene"].append(rec)
        return rec

    def add_sample(self, scene: dict, timestamp: int) -> dict:
        prev = scene["last_sample_token"]
        rec = {
            "token": self.tok(),
            "timestamp": timestamp,
            "prev": prev,
            "next": "",
            "scene_token": scene["token"],
        }
        if prev:
            self.t["sample"][-1]["next"] = rec["token"]
        else:
            scene["first_sample_token"] = rec["token"]
        scene["last_sample_token"] = rec["token"]
        scene["nbr_samples"] += 1
        self.t["sample"].append(rec)
        return rec

    def add_sample_data(
        self,
        sample: dict,
        channel: str,
        pose: np.ndarray,
        filename: str,
        size: tuple[int, int],
        prev: dict | None,
    ) -> dict:
        ep = {
            "token": self.tok(),
            "timestamp": sample["timestamp"],
            "rotation": yaw_quaternion(float(pose[2])),
            "translation": [float(pose[0]), float(pose[1]), 0.0],
        }
        self.t["ego_pose"].append(ep)
        rec = {
            "token": self.tok(),
            "sample_token": sample["token"],
            "ego_pose_token": ep["token"],
            "calibrated_sensor_token": self.calib[channel],
            "timestamp": sample["timestamp"],
            "fileformat": "jpg",
            "is_key_frame": True,
            "height": size[1],
            "width": size[0],
            "filename": filename,
            "prev": prev["token"] if prev else "",
            "next": "",
        }
        if prev:
            prev["next"] = rec["token"]
        self.t["sample_data"].append(rec)
        return rec

    def add_car(
        self,
        sample: dict,
        key: object,
        pose: np.ndarray,
        size: tuple[float, float, float],
        visibility: str,
        attribute: str,
    ) -> dict:
        """Annotate a car (instance ``key``, unique per scene) at world ``pose`` (x, y, yaw) in ``sample``."""
        inst = self.instances.get(key)
        if inst is None:
            inst = {
                "token": self.tok(),
                "category_token": self.car_category,
                "nbr_annotations": 0,
                "first_annotation_token": "",
                "last_annotation_token": "",
            }
            self.instances[key] = inst
            self.t["instance"].append(inst)
        rec = {
            "token": self.tok(),
            "sample_token": sample["token"],
            "instance_token": inst["token"],
            "visibility_token": visibility,
            "attribute_tokens": [self.attributes[attribute]],
            "translation": [float(pose[0]), float(pose[1]), size[2] / 2],
            "size": list(size),
            "rotation": yaw_quaternion(float(pose[2])),
            "prev": inst["last_annotation_token"],
            "next": "",
            "num_lidar_pts": 0,
            "num_radar_pts": 0,
        }
        if inst["last_annotation_token"]:
            self._last_ann[key]["next"] = rec["token"]
        else:
            inst["first_annotation_token"] = rec["token"]
        inst["last_annotation_token"] = rec["token"]
        inst["nbr_annotations"] += 1
        self._last_ann[key] = rec
        self.t["sample_annotation"].append(rec)
        return rec

    def write(self, version_dir: Path) -> None:
        self.t["map"] = [
            {
                "token": self.tok(),
                "log_tokens": logs,
                "category": "semantic_prior",
                "filename": f"maps/basemap/{loc}.png",
            }
            for loc, logs in self.map_logs.items()
        ]
        for name, records in self.t.items():
            write_json(version_dir / f"{name}.json", records)
