"""Argoverse 2 sensor-dataset adapter: the released on-disk layout, read with pyarrow (no av2 devkit).

Layout (av2-api guide, ``guide/src/datasets/sensor.md``; ``AV2SensorDataLoader``)::

    DATAROOT/<split>/<log_id>/city_SE3_egovehicle.feather        timestamp_ns qw qx qy qz tx_m ty_m tz_m
    DATAROOT/<split>/<log_id>/calibration/egovehicle_SE3_sensor.feather   sensor_name qw .. tz_m
    DATAROOT/<split>/<log_id>/calibration/intrinsics.feather     sensor_name fx_px fy_px cx_px cy_px .. height_px width_px
    DATAROOT/<split>/<log_id>/sensors/cameras/<camera>/<timestamp_ns>.jpg
    DATAROOT/<split>/<log_id>/map/log_map_archive_<log_id>____<CITY>_city_<map id>.json

Frames. The city frame is UTM easting/northing minus the city origin's (``holo.osm.resolve_origin``);
the egovehicle frame is x forward, y left, z up about the rear axle's centre; camera frames are
OpenCV's (x right, y down, z forward: the published ``ring_front_center`` rotation is the nuScenes
front camera's), so calibration passes through unchanged. Images are released undistorted: the
intrinsics' k1..k3 are not used (as the devkit's ``PinholeCamera``).

Keyframes. Every camera runs at 20 Hz, triggered as the lidar sweeps past it, so the cameras of one
sweep carry different timestamps. A keyframe is an image of the reference camera (ring_front_center,
or the first camera asked for) picked on a ``keyframe_hz`` grid of times; every other camera
contributes its image nearest in time (within ``MAX_CAMERA_OFFSET_NS``). The ego pose is the one at
the reference image's time (poses interpolated between their timestamps), and each camera's
extrinsics are moved by the ego's planar motion between the two times, so that
``sensor2ego`` maps that camera's points into the keyframe's ego frame.

Synthetic roots (``holo synth --format av2``) also hold ``holo/meta.json`` and the true world
(``holo.data.synth_layout``): as for synthetic nuScenes, the SD map's recorded constant drift is
subtracted (``data.sdmap_drift: corrected``) and building targets come from the true world. Real AV2
needs no alignment (the paper) and has neither file.
"""

from __future__ import annotations

import json
import logging
import math
import re
from functools import cached_property
from pathlib import Path

import numpy as np
import shapely

from holo.config.schema import DataSection
from holo.data import synth_layout
from holo.data.dataset import image_hw
from holo.data.frames import CameraFrame, Frame, LocationMaps
from holo.data.nuscenes import OSM_SUFFIXES, check_sdmap_drift, quaternion_matrix, quaternion_yaw
from holo.errors import InputError
from holo.osm.align import AV2_ORIGINS, resolve_origin
from holo.osm.fetch import AREA_MARGIN_M, BBox

log = logging.getLogger(__name__)

#: The seven ring cameras (av2 ``RingCameras``), front first, then clockwise pairs left/right.
RING_CAMERAS = (
    "ring_front_center",
    "ring_front_left",
    "ring_front_right",
    "ring_side_left",
    "ring_side_right",
    "ring_rear_left",
    "ring_rear_right",
)
STEREO_CAMERAS = ("stereo_front_left", "stereo_front_right")
REFERENCE_CAMERA = "ring_front_center"
SPLITS = ("train", "val", "test")

POSES_FILE = "city_SE3_egovehicle.feather"
EXTRINSICS_FILE = "calibration/egovehicle_SE3_sensor.feather"
INTRINSICS_FILE = "calibration/intrinsics.feather"
POSE_COLUMNS = ("timestamp_ns", "qw", "qx", "qy", "qz", "tx_m", "ty_m", "tz_m")
EXTRINSICS_COLUMNS = ("sensor_name", "qw", "qx", "qy", "qz", "tx_m", "ty_m", "tz_m")
INTRINSICS_COLUMNS = ("sensor_name", "fx_px", "fy_px", "cx_px", "cy_px", "height_px", "width_px")
#: Vector-map file of a log; the city is the part between "____" and "_city_" (``get_city_name``).
MAP_GLOB = "log_map_archive_*.json"
_MAP_NAME = re.compile(r"log_map_archive_(?P<log>.+)____(?P<city>[A-Za-z]+)_city_(?P<map>[^.]*)\.json")

#: Largest time between a keyframe and the image another camera gives it: 1.5 camera periods at 20 Hz
#: (the nearest image is normally within 25 ms; a dropped frame doubles that).
MAX_CAMERA_OFFSET_NS = 75_000_000
#: Default keyframe rate (Hz), as nuScenes' annotated samples.
KEYFRAME_HZ = DataSection.keyframe_hz


def require_pyarrow() -> None:
    """One-line :class:`InputError` when pyarrow, the optional dependency that reads .feather, is missing."""
    try:
        import pyarrow.feather  # noqa: F401
    except ImportError as exc:
        reason = (str(exc).splitlines() or ["not installed"])[0]
        raise InputError(
            f"reading Argoverse 2 data needs pyarrow, which does not import ({reason}): pip install 'holo[av2]'"
        ) from exc


def read_table(path: Path, columns: tuple[str, ...]) -> dict[str, np.ndarray]:
    """The named columns of a .feather file; a missing file or column, or a non-finite number, is an
    :class:`InputError` naming the file and the column."""
    require_pyarrow()
    from pyarrow import feather

    if not path.is_file():
        raise InputError(f"{path} does not exist")
    try:
        table = feather.read_table(path, memory_map=True)
    except (OSError, ValueError) as exc:
        raise InputError(f"cannot read {path} as a feather table: {str(exc).splitlines()[0]}") from exc
    missing = [c for c in columns if c not in table.column_names]
    if missing:
        raise InputError(
            f"{path} has no column {', '.join(repr(c) for c in missing)} "
            f"(it has {', '.join(table.column_names) or 'none'})"
        )
    out = {}
    for c in columns:
        col = table.column(c)
        if col.null_count:
            raise InputError(f"{path}: column {c!r} has {col.null_count} missing values")
        a = col.to_numpy()
        if a.dtype.kind == "f" and not np.isfinite(a).all():
            raise InputError(f"{path}: column {c!r} has NaN or infinite values")
        out[c] = a
    return out


def select_keyframes(stamps: np.ndarray, hz: float | None) -> np.ndarray:
    """Indices into sorted ``stamps`` (ns) of the images nearest to a ``hz`` grid of times starting at the
    first image (each within half a period of its grid time); ``hz`` None keeps every image."""
    if hz is None or len(stamps) == 0:
        return np.arange(len(stamps))
    period = 1e9 / hz
    n = math.floor((stamps[-1] - stamps[0]) / period + 0.5) + 1
    targets = stamps[0] + np.round(np.arange(n) * period).astype(np.int64)
    idx = nearest(stamps, targets)
    keep = np.abs(stamps[idx] - targets) <= period / 2
    return np.unique(idx[keep])


def nearest(sorted_values: np.ndarray, queries: np.ndarray) -> np.ndarray:
    """Index of the nearest element of ``sorted_values`` to each query (ties to the earlier one)."""
    i = np.clip(np.searchsorted(sorted_values, queries), 1, max(len(sorted_values) - 1, 1))
    left = sorted_values[i - 1]
    right = sorted_values[np.minimum(i, len(sorted_values) - 1)]
    return np.where(
        np.abs(queries - left) <= np.abs(right - queries), i - 1, np.minimum(i, len(sorted_values) - 1)
    )


class _Poses:
    """A log's ego poses (x, y, yaw) in the city frame, interpolated between their timestamps."""

    def __init__(self, path: Path) -> None:
        t = read_table(path, POSE_COLUMNS)
        order = np.argsort(t["timestamp_ns"], kind="stable")
        self.t = t["timestamp_ns"].astype(np.int64)[order]
        if len(self.t) == 0:
            raise InputError(f"{path} has no poses")
        q = np.stack([t[k] for k in ("qw", "qx", "qy", "qz")], -1)[order]
        self.xy = np.stack([t["tx_m"], t["ty_m"]], -1)[order].astype(np.float64)
        self.yaw = np.unwrap(quaternion_yaw(q))
        self.path = path

    def covers(self, ts: int) -> bool:
        return self.t[0] - MAX_CAMERA_OFFSET_NS <= ts <= self.t[-1] + MAX_CAMERA_OFFSET_NS

    def at(self, ts: int) -> np.ndarray:
        """(x, y, yaw) at ``ts`` ns: the recorded pose, or linear interpolation between the two around it."""
        rel = float(ts - self.t[0])
        tt = (self.t - self.t[0]).astype(np.float64)
        x, y = (float(np.interp(rel, tt, self.xy[:, k])) for k in (0, 1))
        yaw = float(np.interp(rel, tt, self.yaw))
        return np.array([x, y, math.atan2(math.sin(yaw), math.cos(yaw))])


def _rot_z(a: float) -> np.ndarray:
    c, s = math.cos(a), math.sin(a)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def log_city(log_dir: Path) -> str:
    """A log's city code (``PIT``, ...) from the name of its vector-map file."""
    files = sorted((log_dir / "map").glob(MAP_GLOB))
    if not files:
        raise InputError(
            f"{log_dir / 'map'} has no {MAP_GLOB}: a log's city is read from its vector map's name, "
            "log_map_archive_<log_id>____<CITY>_city_<id>.json"
        )
    m = _MAP_NAME.fullmatch(files[0].name)
    city = m.group("city").upper() if m else None
    if city not in AV2_ORIGINS:
        raise InputError(
            f"{files[0]}: no known city in the name (expected log_map_archive_<log_id>____<CITY>_city_<id>.json "
            f"with CITY one of {', '.join(AV2_ORIGINS)})"
        )
    return city


def drivable_areas(path: Path) -> list[shapely.Polygon]:
    """The ``drivable_areas`` polygons of a vector-map JSON file, in the city frame (z dropped)."""
    try:
        data = json.loads(path.read_text())
    except (OSError, ValueError) as exc:
        raise InputError(f"cannot read {path} as JSON: {exc}") from exc
    if not isinstance(data, dict) or not isinstance(data.get("drivable_areas"), dict):
        raise InputError(f"{path} has no 'drivable_areas' object")
    polys = []
    for key, area in data["drivable_areas"].items():
        try:
            xy = [(float(v["x"]), float(v["y"])) for v in area["area_boundary"]]
        except (KeyError, TypeError, ValueError) as exc:
            raise InputError(f"{path}: drivable area {key} has no valid 'area_boundary' x/y points") from exc
        if len(xy) < 3:
            continue
        geom = shapely.make_valid(shapely.Polygon(xy))
        polys.extend(g for g in shapely.get_parts(geom) if isinstance(g, shapely.Polygon) and g.area > 0)
    return polys


class AV2Adapter:
    """Keyframes and maps of an Argoverse 2 sensor-dataset root (split folders of logs)."""

    def __init__(
        self,
        dataroot: str | Path,
        osm_dir: str | Path | None = None,
        cameras: tuple[str, ...] = RING_CAMERAS,
        keyframe_hz: float | str | None = KEYFRAME_HZ,
        sdmap_drift: str = DataSection.sdmap_drift,
    ) -> None:
        self.dataroot = Path(dataroot)
        if not self.dataroot.is_dir():
            raise InputError(f"data.dataroot {self.dataroot} is not a directory")
        self.sdmap_drift = check_sdmap_drift(sdmap_drift)
        #: ``holo synth --format av2``'s sidecar (None for real AV2): the SD map's errors, the true world.
        meta = synth_layout.read_meta(self.dataroot)
        self.holo_meta = meta if meta is not None and meta.get("layout") == "av2" else None
        self.cameras = tuple(str(c) for c in cameras)
        unknown = [c for c in self.cameras if c not in (*RING_CAMERAS, *STEREO_CAMERAS)]
        if unknown or not self.cameras or len(set(self.cameras)) != len(self.cameras):
            raise InputError(
                f"data.cameras {list(self.cameras)}: Argoverse 2 cameras are distinct names among "
                f"{', '.join((*RING_CAMERAS, *STEREO_CAMERAS))}"
            )
        if keyframe_hz is not None:
            raw = keyframe_hz
            try:
                keyframe_hz = float(keyframe_hz)
            except (TypeError, ValueError):
                keyframe_hz = math.nan
            if not (math.isfinite(keyframe_hz) and keyframe_hz > 0):
                raise InputError(
                    f"data.keyframe_hz must be a positive rate in Hz or null (every image), got {raw!r}"
                )
        self.keyframe_hz = keyframe_hz
        self.reference = REFERENCE_CAMERA if REFERENCE_CAMERA in self.cameras else self.cameras[0]
        #: OSM extracts: ``osm_dir``, else DATAROOT/osm (where ``holo synth --format av2`` puts them).
        self.osm_dir = Path(osm_dir) if osm_dir else self.dataroot / "osm"
        if not any((self.dataroot / s).is_dir() for s in SPLITS):
            raise InputError(
                f"{self.dataroot} holds none of the Argoverse 2 split folders {', '.join(SPLITS)}/<log_id>/"
            )
        require_pyarrow()

    def split_logs(self, split: str) -> list[Path]:
        """Log folders of a split folder (``all``: of every split folder), sorted by split then log id."""
        splits = [s for s in SPLITS if (self.dataroot / s).is_dir()] if split == "all" else [split]
        if split != "all" and not (self.dataroot / split).is_dir():
            found = [s for s in SPLITS if (self.dataroot / s).is_dir()]
            raise InputError(
                f"unknown split '{split}' for {self.dataroot}: no folder {self.dataroot / split} "
                f"(found: {', '.join(found)})"
            )
        return [p for s in splits for p in sorted((self.dataroot / s).iterdir()) if p.is_dir()]

    @cached_property
    def _cities(self) -> dict[Path, str]:
        return {p: log_city(p) for p in self.split_logs("all")}

    def city_area(self, city: str, margin_m: float = AREA_MARGIN_M) -> BBox:
        """The WGS84 box around every ego pose of this root's logs in ``city`` plus ``margin_m`` (a tile
        at the edge reaches ~90 m beyond the car): the area whose OSM a localization there needs."""
        logs = [p for p, c in self._cities.items() if c == city]
        if not logs:
            found = sorted(set(self._cities.values()))
            raise InputError(
                f"{self.dataroot} has no logs in {city!r} (cities found: {', '.join(found) or 'none'})"
            )
        xy = np.concatenate([_Poses(p / POSES_FILE).xy for p in logs])
        lo, hi = xy.min(0) - margin_m, xy.max(0) + margin_m
        corners = np.array([[lo[0], lo[1]], [lo[0], hi[1]], [hi[0], lo[1]], [hi[0], hi[1]]])
        lon, lat = resolve_origin(city).unproject(corners).T
        return BBox(float(lat.min()), float(lon.min()), float(lat.max()), float(lon.max()))

    def frames(self, split: str) -> list[Frame]:
        out: list[Frame] = []
        for log_dir in self.split_logs(split):
            out.extend(self._log_frames(log_dir))
        return out

    def _image_stamps(self, log_dir: Path, camera: str) -> np.ndarray:
        folder = log_dir / "sensors" / "cameras" / camera
        if not folder.is_dir():
            raise InputError(f"log {log_dir.name} has no images of camera {camera}: {folder} does not exist")
        stamps = []
        for p in folder.glob("*.jpg"):
            if not p.stem.isdigit():
                raise InputError(f"{p}: camera images must be named <timestamp_ns>.jpg")
            stamps.append(int(p.stem))
        if not stamps:
            raise InputError(f"{folder} has no <timestamp_ns>.jpg images")
        return np.sort(np.array(stamps, dtype=np.int64))

    def _calibration(
        self, log_dir: Path
    ) -> dict[str, tuple[np.ndarray, np.ndarray, np.ndarray, tuple[int, int]]]:
        """camera -> (K, sensor->ego rotation, translation, (width_px, height_px) that K refers to)."""
        ext_path, int_path = log_dir / EXTRINSICS_FILE, log_dir / INTRINSICS_FILE
        ext = read_table(ext_path, EXTRINSICS_COLUMNS)
        intr = read_table(int_path, INTRINSICS_COLUMNS)
        ext_row = {str(n): i for i, n in enumerate(ext["sensor_name"])}
        int_row = {str(n): i for i, n in enumerate(intr["sensor_name"])}
        out = {}
        for cam in self.cameras:
            for path, rows in ((ext_path, ext_row), (int_path, int_row)):
                if cam not in rows:
                    raise InputError(f"{path} has no row for sensor_name '{cam}'")
            i, j = ext_row[cam], int_row[cam]
            rot = quaternion_matrix([ext[k][i] for k in ("qw", "qx", "qy", "qz")])
            trans = np.array([ext[k][i] for k in ("tx_m", "ty_m", "tz_m")], dtype=np.float64)
            k = np.array(
                [
                    [intr["fx_px"][j], 0.0, intr["cx_px"][j]],
                    [0.0, intr["fy_px"][j], intr["cy_px"][j]],
                    [0.0, 0.0, 1.0],
                ],
                dtype=np.float64,
            )
            out[cam] = (k, rot, trans, (int(intr["width_px"][j]), int(intr["height_px"][j])))
        return out

    def _log_frames(self, log_dir: Path) -> list[Frame]:
        log_id, city = log_dir.name, log_city(log_dir)
        poses = _Poses(log_dir / POSES_FILE)
        calib = self._calibration(log_dir)
        stamps = {cam: self._image_stamps(log_dir, cam) for cam in self.cameras}
        intrinsics, sizes = {}, {}
        for cam, (k, _, _, (w0, h0)) in calib.items():
            # K refers to the released image size; a dataset with resized images keeps its calibration.
            h, w = image_hw(log_dir / "sensors" / "cameras" / cam / f"{stamps[cam][0]}.jpg")
            if (w, h) != (w0, h0):
                sx, sy = w / w0, h / h0
                k = k.copy()
                k[0, 0], k[1, 1] = k[0, 0] * sx, k[1, 1] * sy
                k[0, 2], k[1, 2] = (k[0, 2] + 0.5) * sx - 0.5, (k[1, 2] + 0.5) * sy - 0.5
            intrinsics[cam], sizes[cam] = k, (h, w)  # every image of the camera must keep that size
        ref = stamps[self.reference]
        frames, dropped = [], 0
        for t_ref in ref[select_keyframes(ref, self.keyframe_hz)]:
            picked = {cam: int(s[nearest(s, np.array([t_ref]))[0]]) for cam, s in stamps.items()}
            if not poses.covers(int(t_ref)) or any(
                abs(t - t_ref) > MAX_CAMERA_OFFSET_NS for t in picked.values()
            ):
                dropped += 1
                continue
            ego = poses.at(int(t_ref))
            cams = []
            for cam in self.cameras:
                _, rot, trans, _ = calib[cam]
                t_cam = picked[cam]
                if t_cam != t_ref:
                    # The ego's planar motion from the keyframe to this camera's exposure.
                    other = poses.at(t_cam)
                    c, s = math.cos(ego[2]), math.sin(ego[2])
                    dx, dy = other[0] - ego[0], other[1] - ego[1]
                    rz = _rot_z(other[2] - ego[2])
                    rot, trans = rz @ rot, rz @ trans + np.array([c * dx + s * dy, -s * dx + c * dy, 0.0])
                cams.append(
                    CameraFrame(
                        name=cam,
                        image_path=log_dir / "sensors" / "cameras" / cam / f"{t_cam}.jpg",
                        intrinsics=intrinsics[cam],
                        sensor2ego_rot=rot,
                        sensor2ego_trans=trans,
                        size=sizes[cam],
                    )
                )
            frames.append(
                Frame(
                    token=f"{log_id}_{int(t_ref)}",
                    scene=log_id,
                    location=city,
                    cameras=tuple(cams),
                    ego_pose=(float(ego[0]), float(ego[1]), float(ego[2])),
                )
            )
        if dropped:
            log.warning(
                "log %s: %d of %d keyframes dropped (a camera without an image within %d ms, or no pose)",
                log_id,
                dropped,
                dropped + len(frames),
                MAX_CAMERA_OFFSET_NS // 1_000_000,
            )
        return frames

    def location_maps(self, location: str, with_hd: bool = True) -> LocationMaps:
        city = location.upper()
        if city not in AV2_ORIGINS:
            raise InputError(f"unknown Argoverse 2 city '{location}'; known: {', '.join(AV2_ORIGINS)}")
        offset, truth, meta = (0.0, 0.0), None, self.holo_meta
        if meta is not None and meta.get("city") == city:  # synthetic: as the nuScenes adapter does
            offset = synth_layout.drift_offset(meta, self.sdmap_drift)
            truth = self.dataroot / meta["truth"] if meta.get("truth") else None
        maps = LocationMaps(osm_path=self._find_osm(city), origin=city, offset_m=offset, truth_path=truth)
        if not maps.osm_path.is_file():
            raise InputError(
                f"city '{city}' has no OSM coverage: {maps.osm_path} does not exist "
                f"(data.osm_dir holds <CITY>.osm.pbf, .osm or .osm.bz2; default DATAROOT/osm)"
            )
        if with_hd:
            maps.hd_drivable = self._hd_drivable(city)
        return maps

    def _find_osm(self, city: str) -> Path:
        for suffix in OSM_SUFFIXES:
            p = self.osm_dir / f"{city}{suffix}"
            if p.is_file():
                return p
        return self.osm_dir / f"{city}.osm.pbf"

    def _hd_drivable(self, city: str) -> list[shapely.Polygon]:
        """Drivable areas of the vector maps of every log of ``city`` (all split folders): each log's map
        covers the surroundings of its drive, so together they cover every keyframe of the city."""
        polys: list[shapely.Polygon] = []
        for log_dir, c in self._cities.items():
            if c == city:
                polys.extend(drivable_areas(sorted((log_dir / "map").glob(MAP_GLOB))[0]))
        return polys
