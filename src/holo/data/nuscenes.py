"""nuScenes adapter (official devkit): real nuScenes and holo's synthetic nuScenes-format datasets.

Real nuScenes uses the official scene splits (``create_splits_scenes``: train 700 / val 150, or the
mini splits for v1.0-mini) and OSM extracts supplied by the user (``osm_dir/<location>.osm[.pbf|.bz2]``),
aligned with the built-in city origins and drift. A synthetic dataset written by ``holo synth`` carries
its own split file, SD map and origin in ``DATAROOT/holo/``.
"""

from __future__ import annotations

import json
from functools import cached_property
from pathlib import Path, PurePosixPath

import numpy as np
import shapely
from scipy.spatial.transform import Rotation

from holo.config.schema import DataSection
from holo.data import synth_layout
from holo.data.frames import CameraFrame, Frame, LocationMaps
from holo.errors import InputError

CAMERAS = ("CAM_FRONT_LEFT", "CAM_FRONT", "CAM_FRONT_RIGHT", "CAM_BACK_LEFT", "CAM_BACK", "CAM_BACK_RIGHT")
OSM_SUFFIXES = (".osm.pbf", ".osm", ".osm.bz2")
#: ``corrected`` subtracts a synthetic SD map's recorded constant drift, as the paper corrects each
#: nuScenes city's OSM drift with a constant (no method can observe a constant shift in one tile);
#: ``uncorrected`` keeps it, as a robustness setting. Real data always gets the built-in corrections.
SDMAP_DRIFT = ("corrected", "uncorrected")


def check_sdmap_drift(value: str) -> str:
    """``data.sdmap_drift`` itself, or an ``InputError`` naming the choices."""
    if value not in SDMAP_DRIFT:
        raise InputError(f"data.sdmap_drift must be one of {SDMAP_DRIFT}, got {value!r}")
    return value


def quaternion_matrix(q_wxyz) -> np.ndarray:
    """3x3 rotation of a [w, x, y, z] quaternion, or [N, 3, 3] of [N, 4] (nuScenes' order; normalised
    first, as the devkit does)."""
    q = np.asarray(q_wxyz, dtype=np.float64)
    return Rotation.from_quat(q[..., [1, 2, 3, 0]]).as_matrix()


def quaternion_yaw(q_wxyz):
    """Yaw of a [w, x, y, z] rotation (float), or of [N, 4] ([N]): the heading of its x axis, CCW from east."""
    r = quaternion_matrix(q_wxyz)
    yaw = np.arctan2(r[..., 1, 0], r[..., 0, 0])
    return float(yaw) if yaw.ndim == 0 else yaw


def require_devkit() -> None:
    """One-line :class:`InputError` (not a traceback) when nuscenes-devkit, an optional dependency, is missing."""
    try:
        import nuscenes  # noqa: F401
    except ImportError as exc:
        raise InputError(
            "reading nuScenes-format datasets needs nuscenes-devkit, not installed: pip install 'holo[nuscenes]'"
        ) from exc


def find_version(dataroot: Path) -> str:
    """The one table folder (``v1.0-*`` holding ``scene.json``) of a dataroot; several or none is an error."""
    found = sorted(p.name for p in dataroot.glob("v1.0-*") if (p / "scene.json").is_file())
    if len(found) != 1:
        what = f"several ({', '.join(found)})" if found else "none"
        raise InputError(
            f"{dataroot}: data.version is not set and the dataroot holds {what} of the nuScenes table "
            "folders v1.0-*/scene.json: pass data.version=..."
        )
    return found[0]


#: The tables the nuScenes devkit loads (``NuScenes.table_names``).
DEVKIT_TABLES = (
    "category",
    "attribute",
    "visibility",
    "instance",
    "sensor",
    "calibrated_sensor",
    "ego_pose",
    "log",
    "scene",
    "sample",
    "sample_data",
    "sample_annotation",
    "map",
)


def table_problem(folder: Path) -> str | None:
    """What is wrong with a table folder, as one line naming the file (None: nothing found): a table
    missing, not JSON, not a list, or holding a record that is not an object with a string token."""
    for table in DEVKIT_TABLES:
        path = folder / f"{table}.json"
        if not path.is_file():
            return f"{path}: missing (the nuScenes devkit needs every table)"
        try:
            rows = json.loads(path.read_text())
        except (json.JSONDecodeError, UnicodeDecodeError) as exc:
            return f"{path}: not valid JSON ({exc})"
        if not isinstance(rows, list):
            return f"{path}: holds a JSON {type(rows).__name__}, expected a list of records"
        for i, row in enumerate(rows):
            if not isinstance(row, dict) or not isinstance(row.get("token"), str):
                return f"{path}: record {i} is not an object with a string 'token'"
    return None


class NuScenesAdapter:
    """Keyframes and maps of a nuScenes dataroot through ``nuscenes.nuscenes.NuScenes``."""

    def __init__(
        self,
        dataroot: str | Path,
        version: str | None = None,
        osm_dir: str | Path | None = None,
        cameras: tuple[str, ...] = CAMERAS,
        sdmap_drift: str = DataSection.sdmap_drift,
    ) -> None:
        self.sdmap_drift = check_sdmap_drift(sdmap_drift)
        self.dataroot = Path(dataroot)
        if not self.dataroot.is_dir():
            raise InputError(f"data.dataroot {self.dataroot} is not a directory")
        self.version = version or find_version(self.dataroot)
        self.osm_dir = Path(osm_dir) if osm_dir else None
        self.cameras = tuple(cameras)
        if not (self.dataroot / self.version).is_dir():
            raise InputError(
                f"{self.dataroot}: no nuScenes tables for version '{self.version}' "
                f"(expected {self.dataroot / self.version}/)"
            )
        self.holo_meta = synth_layout.read_meta(self.dataroot)
        require_devkit()

    @cached_property
    def nusc(self):
        from nuscenes.nuscenes import NuScenes

        try:
            nusc = NuScenes(version=self.version, dataroot=str(self.dataroot), verbose=False)
        except Exception as exc:  # the devkit's errors on a damaged table name no file: find it
            folder = self.dataroot / self.version
            raise InputError(
                table_problem(folder) or f"{folder}: the nuScenes devkit cannot read these tables: {exc!r}"
            ) from exc
        for table in nusc.table_names:
            rows = getattr(nusc, table)
            if len(nusc._token2ind[table]) != len(rows):  # the devkit keeps the last row of a token
                seen: set[str] = set()
                dup = next(r["token"] for r in rows if r["token"] in seen or seen.add(r["token"]))
                raise InputError(
                    f"{self.dataroot / self.version / (table + '.json')}: token {dup} appears more than once"
                )
        return nusc

    @property
    def is_synthetic(self) -> bool:
        return self.holo_meta is not None

    def split_scenes(self, split: str) -> list[str]:
        """Scene names of a split: holo's split file for synthetic data, else the official splits.

        ``all`` is every scene of the tables.
        """
        if split == "all":
            return [scene["name"] for scene in self.nusc.scene]
        if self.is_synthetic:
            splits = synth_layout.read_splits(self.dataroot)
        else:
            from nuscenes.utils.splits import create_splits_scenes

            splits = create_splits_scenes()
            if "mini" in self.version:
                splits = {**splits, "train": splits["mini_train"], "val": splits["mini_val"]}
        if split not in splits:
            raise InputError(
                f"unknown split '{split}' for {self.dataroot} ({self.version}); known: {', '.join(sorted(splits))}"
            )
        return list(splits[split])

    def frames(self, split: str) -> list[Frame]:
        wanted = set(self.split_scenes(split))
        nusc = self.nusc
        if self.is_synthetic and (missing := wanted - {scene["name"] for scene in nusc.scene}):
            # The official splits name every scene of trainval; holo's own split file names only its own.
            raise InputError(
                f"{self.dataroot / synth_layout.SPLITS}: split '{split}' names scene(s) the tables lack: "
                f"{', '.join(sorted(missing)[:5])}"
            )
        out: list[Frame] = []
        for scene in nusc.scene:
            if scene["name"] not in wanted:
                continue
            location = nusc.get("log", scene["log_token"])["location"]
            token = scene["first_sample_token"]
            while token:
                sample = nusc.get("sample", token)
                out.append(self._frame(sample, scene["name"], location))
                token = sample["next"]
        return out

    def _frame(self, sample: dict, scene: str, location: str) -> Frame:
        nusc = self.nusc
        cams = []
        ego = None
        for name in self.cameras:
            if name not in sample["data"]:
                raise InputError(f"sample {sample['token']} of scene {scene} has no {name} image")
            sd = nusc.get("sample_data", sample["data"][name])
            cs = nusc.get("calibrated_sensor", sd["calibrated_sensor_token"])
            if ego is None:
                # All cameras of a keyframe share the ego pose of the front camera's timestamp (as LSS does).
                ep = nusc.get("ego_pose", sd["ego_pose_token"])
                ego = (
                    float(ep["translation"][0]),
                    float(ep["translation"][1]),
                    quaternion_yaw(ep["rotation"]),
                )
            filename = PurePosixPath(sd["filename"])
            if filename.is_absolute() or ".." in filename.parts:
                # A dataroot's files lie inside it (its samples/ may be a link to another disk).
                raise InputError(
                    f"{self.dataroot / self.version / 'sample_data.json'}: sample_data {sd['token']} names "
                    f"{sd['filename']!r}, outside the dataroot"
                )
            cams.append(
                CameraFrame(
                    name=name,
                    image_path=self.dataroot / filename,
                    intrinsics=np.asarray(cs["camera_intrinsic"], dtype=np.float64),
                    sensor2ego_rot=quaternion_matrix(cs["rotation"]),
                    sensor2ego_trans=np.asarray(cs["translation"], dtype=np.float64),
                    size=(int(sd["height"]), int(sd["width"]))
                    if sd.get("height") and sd.get("width")
                    else None,
                )
            )
        return Frame(token=sample["token"], scene=scene, location=location, cameras=tuple(cams), ego_pose=ego)

    def location_maps(self, location: str, with_hd: bool = True) -> LocationMaps:
        if self.is_synthetic:
            locs = self.holo_meta.get("locations", {})
            if location not in locs:
                raise InputError(f"{self.dataroot / synth_layout.META} has no location '{location}'")
            entry = locs[location]
            lat, lon = entry["origin"][:2]
            maps = LocationMaps(
                osm_path=self.dataroot / entry["sdmap"],
                origin=f"{lat!r},{lon!r}",
                offset_m=synth_layout.drift_offset(entry, self.sdmap_drift),
                truth_path=self.dataroot / entry["truth"] if entry.get("truth") else None,
            )
        else:
            maps = LocationMaps(osm_path=self._find_osm(location), origin=location)
        if not maps.osm_path.is_file():
            raise InputError(f"location '{location}' has no OSM coverage: {maps.osm_path} does not exist")
        if with_hd:
            maps.hd_drivable = self._hd_drivable(location)
        return maps

    def _find_osm(self, location: str) -> Path:
        if self.osm_dir is None:
            raise InputError(
                "real nuScenes needs data.osm_dir: a folder with <location>.osm.pbf (or .osm, .osm.bz2)"
            )
        for suffix in OSM_SUFFIXES:
            p = self.osm_dir / f"{location}{suffix}"
            if p.is_file():
                return p
        return self.osm_dir / f"{location}.osm.pbf"

    def _hd_drivable(self, location: str) -> list:
        """Drivable-area polygons of the HD map expansion, in the map (= ENU) frame."""
        if not (self.dataroot / "maps" / "expansion" / f"{location}.json").is_file():
            return []
        from holo.data.nuscenes_map import open_map

        nmap = open_map(self.dataroot, location)
        polys = []
        for rec in nmap.drivable_area:
            for ptoken in rec["polygon_tokens"]:
                # Map polygons may touch themselves; repair rather than drop them.
                geom = shapely.make_valid(nmap.extract_polygon(ptoken))
                polys.extend(
                    g for g in shapely.get_parts(geom) if isinstance(g, shapely.Polygon) and not g.is_empty
                )
        return polys
