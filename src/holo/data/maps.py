"""Map tiles for training samples, cut from city-scale rasters cached on disk per location.

Per location four rasters are built once (``holo.osm.CityRaster``) and reused by every sample:

- ``input``: the network's map input, OSM roads (and the feature classes' lines) as 1 px lines,
  filled buildings and areas, points as discs, at the map mpp;
- ``map_target``: map segmentation target, roads ``road_width_m`` wide (5 m, facts.md), feature lines
  as bands of their class's width, buildings, areas and discs as in the input;
- ``bev_osm``: the same at the BEV mpp, for BEV targets (roads for ``osm_road``, the other classes
  always);
- ``bev_hd``: the HD-map drivable area at the BEV mpp (``hd_drivable``);
- ``bev_truth``: the true world's classes at the BEV mpp (synthetic data), for BEV targets that show
  what the cameras see rather than what the SD map says (``data.bev_buildings``).

Every raster but ``bev_hd`` holds the map classes (``map.classes``) in their order.
"""

from __future__ import annotations

import hashlib
import logging
import warnings
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import shapely

from holo.config.schema import DataSection
from holo.data.frames import DatasetAdapter, LocationMaps
from holo.errors import InputError
from holo.geometry import GridSpec
from holo.osm import CLASSES, Building, OSMMap, OSMStats, read_osm, resolve_origin
from holo.osm.raster import CACHE_VERSION, CityRaster, OutsideMapWarning

log = logging.getLogger(__name__)


@dataclass
class SampleTiles:
    map_input: np.ndarray  # [C, Hm, Wm] at the prior, one channel per map class
    map_target: np.ndarray  # [C, Hm, Wm] at the prior
    bev_target: np.ndarray  # [C, Hb, Wb] at the ground truth


def prior_tile(raster: CityRaster, prior, grid: GridSpec, where: str) -> np.ndarray:
    """The map-input tile [C, Hm, Wm] at a prior (x, y, yaw); a prior whose tile lies entirely outside
    the raster raises ``InputError`` naming ``where`` (e.g. "the OSM map of 'boston-seaport'") instead of a zero tile."""
    with warnings.catch_warnings():
        warnings.simplefilter("error", OutsideMapWarning)
        try:
            return raster.tile(*prior, grid)
        except OutsideMapWarning as exc:
            raise InputError(
                f"prior {[round(float(v), 1) for v in prior]} has no OSM coverage: its tile lies outside {where}"
            ) from exc


def polygons_as_map(polygons: list[shapely.Polygon], like: OSMMap) -> OSMMap:
    """Wrap arbitrary polygons (e.g. HD drivable area) as the 'building' layer of a map, to rasterize them."""
    b = shapely.total_bounds(polygons) if polygons else None
    return OSMMap(
        roads=[],
        buildings=[Building(osm_id=i, polygon=p) for i, p in enumerate(polygons)],
        stats=OSMStats(),
        alignment=like.alignment,
        bounds=tuple(float(v) for v in b) if b is not None else None,
        source=f"{like.source} (HD drivable)",
    )


class MapProvider:
    """Builds (or loads from ``cache_dir``) the rasters of each location and cuts sample tiles of the
    map ``classes`` (``map.classes``: road and building first)."""

    def __init__(
        self,
        adapter: DatasetAdapter,
        cache_dir: Path,
        road_width_m: float = DataSection.road_width_m,
        classes: tuple[str, ...] = CLASSES,
    ) -> None:
        self.adapter = adapter
        self.cache_dir = Path(cache_dir)
        self.road_width_m = road_width_m
        self.classes = tuple(classes)
        self._rasters: dict[tuple, CityRaster] = {}
        self._maps: dict[str, tuple[LocationMaps, OSMMap]] = {}
        self._truth: dict[str, OSMMap] = {}
        self._use_truth: dict[tuple[str, str], bool] = {}

    def _location(self, location: str) -> tuple[LocationMaps, OSMMap]:
        if location not in self._maps:
            lm = self.adapter.location_maps(location)
            osm = read_osm(
                lm.osm_path,
                resolve_origin(lm.origin, lm.offset_m),
                progress=False,
                feature_classes=self.classes[2:],
            )
            if not osm.roads and not osm.buildings:
                raise InputError(f"location '{location}': {lm.osm_path} has no roads or buildings")
            self._maps[location] = (lm, osm)
        return self._maps[location]

    def truth_source(self, location: str, bev_buildings: str) -> bool:
        """Whether BEV targets of ``location`` come from the true world (``data.bev_buildings``)."""
        key = (location, bev_buildings)
        if key in self._use_truth:
            return self._use_truth[key]
        lm, _ = self._location(location)
        has = lm.truth_path is not None and lm.truth_path.is_file()
        if bev_buildings == "truth" and not has:
            raise InputError(
                f"data.bev_buildings=truth: location '{location}' has no true-world map (synthetic data only); "
                "use data.bev_buildings=sdmap"
            )
        self._use_truth[key] = has and bev_buildings != "sdmap"
        return self._use_truth[key]

    def _truth_map(self, location: str) -> OSMMap:
        if location not in self._truth:
            lm, _ = self._location(location)
            self._truth[location] = read_osm(
                lm.truth_path, resolve_origin(lm.origin), progress=False, feature_classes=self.classes[2:]
            )
        return self._truth[location]

    def raster(self, location: str, kind: str, mpp: float) -> CityRaster:
        key = (location, kind, mpp)
        if key in self._rasters:
            return self._rasters[key]
        lm, osm = self._location(location)
        width = None if kind == "input" else self.road_width_m
        src_path = lm.truth_path if kind == "bev_truth" else lm.osm_path
        stamp = src_path.stat()
        offset = (0.0, 0.0) if kind == "bev_truth" else lm.offset_m
        digest = hashlib.sha1(
            f"{src_path.resolve()}|{stamp.st_size}|{stamp.st_mtime_ns}|{lm.origin}|{offset}|{kind}|{mpp}|{width}|"
            f"{len(lm.hd_drivable)}|{','.join(self.classes) if kind != 'bev_hd' else ''}|v{CACHE_VERSION}".encode()
        ).hexdigest()[:12]
        path = self.cache_dir / f"{location}-{kind}-{mpp:g}-{digest}.npz"
        raster = None
        if path.is_file():
            try:
                raster = CityRaster.load(path)
            except InputError as exc:  # holo's own file (its name carries the digest): build it anew
                log.warning("rebuilding a damaged map cache: %s", exc)
        if raster is None:
            log.info("building %s raster of %s at %g m/px -> %s", kind, location, mpp, path)
            if kind == "bev_hd":
                if not lm.hd_drivable:
                    raise InputError(
                        f"location '{location}' has no HD drivable area; use data.bev_target=osm_road"
                    )
                source, classes = polygons_as_map(lm.hd_drivable, osm), ("building",)
            elif kind == "bev_truth":
                source, classes = self._truth_map(location), self.classes
            else:
                source, classes = osm, self.classes
            raster = CityRaster.build(source, mpp, road_width_m=width, classes=classes)
            try:
                self.cache_dir.mkdir(parents=True, exist_ok=True)
                raster.save(path)
            except OSError as exc:  # a full or read-only disk: the raster is built, only not kept
                log.warning(
                    "cannot cache the map raster at %s (%s): it is rebuilt by every run until "
                    "data.cache_dir names a writable folder",
                    path,
                    exc.strerror or exc,
                )
        self._rasters[key] = raster
        return raster

    def prepare(
        self,
        locations: set[str],
        bev_grid: GridSpec,
        map_grid: GridSpec,
        bev_target: str,
        bev_buildings: str = "auto",
    ) -> None:
        """Build every raster up front (in the main process, before loader workers fork)."""
        for loc in sorted(locations):
            truth = self.truth_source(loc, bev_buildings)
            for kind, mpp in self._kinds(bev_grid, map_grid, bev_target, truth):
                self.raster(loc, kind, mpp)

    @staticmethod
    def _kinds(
        bev_grid: GridSpec, map_grid: GridSpec, bev_target: str, truth: bool = False
    ) -> list[tuple[str, float]]:
        kinds = [("input", map_grid.mpp), ("map_target", map_grid.mpp)]
        kinds.append(("bev_truth" if truth else "bev_osm", bev_grid.mpp))
        return kinds + ([("bev_hd", bev_grid.mpp)] if bev_target == "hd_drivable" else [])

    def sample_tiles(
        self,
        location: str,
        prior: tuple[float, float, float],
        gt: tuple[float, float, float],
        bev_grid: GridSpec,
        map_grid: GridSpec,
        bev_target: str,
        bev_buildings: str = "auto",
    ) -> SampleTiles:
        map_input = prior_tile(
            self.raster(location, "input", map_grid.mpp), prior, map_grid, f"the OSM map of '{location}'"
        )
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", OutsideMapWarning)
            map_target = self.raster(location, "map_target", map_grid.mpp).tile(*prior, map_grid)
            bev_kind = "bev_truth" if self.truth_source(location, bev_buildings) else "bev_osm"
            bev = self.raster(location, bev_kind, bev_grid.mpp).tile(*gt, bev_grid)
            if bev_target == "hd_drivable":
                bev[0] = self.raster(location, "bev_hd", bev_grid.mpp).tile(*gt, bev_grid)[0]
        return SampleTiles(map_input, map_target, bev)
