"""Heading-up raster tiles of OSM roads and buildings, drawn directly or cut from a city-scale cache.

Conventions (docs/conventions.md, ``holo.geometry.GridSpec``): a tile centred at world pose
(x, y, yaw) puts a point at (forward f, left l) metres from the centre at continuous pixel
``(u, v) = (W/2 - l/mpp, H/2 - f/mpp)``, pixel centres at +0.5. cv2 puts integer coordinates at pixel
centres, so drawing coordinates are ``(u, v) - 0.5``, passed with ``SHIFT`` fractional bits.

Output arrays are uint8 [C, H, W] of 0/1, one channel per class in the requested order.
"""

from __future__ import annotations

import json
import math
import os
import warnings
import zipfile
from dataclasses import dataclass, field
from pathlib import Path
from typing import BinaryIO

import cv2
import numpy as np
import shapely
from matplotlib.path import Path as MplPath

from holo.errors import InputError
from holo.files import atomic_write
from holo.geometry import GridSpec
from holo.log import progress_bar
from holo.osm.align import Alignment
from holo.osm.classes import ALL_CLASSES, CLASSES, class_geometry
from holo.osm.index import MapIndex, tile_footprint
from holo.osm.reader import OSMMap

#: Largest city raster built in memory (all classes, uint8).
MAX_RASTER_BYTES = 4 * 2**30


#: Fractional bits of the fixed-point coordinates handed to cv2 (1/16 px).
SHIFT = 4

CACHE_VERSION = 5  # 5: feature classes; 1 px lines of every line class kept as vectors

#: Supersampled pixels rasterized at once while building a cache (bounds its memory).
STRIP_PIXELS = 1 << 25


class OutsideMapWarning(UserWarning):
    """A tile was requested entirely outside the map extract; an all-zero tile is returned."""


def _check_classes(classes: tuple[str, ...] | list[str]) -> tuple[str, ...]:
    classes = tuple(classes)
    unknown = [c for c in classes if c not in ALL_CLASSES]
    if unknown or not classes:
        raise InputError(f"unknown map classes {unknown or classes!r}: choose from {', '.join(ALL_CLASSES)}")
    if len(set(classes)) != len(classes):
        raise InputError(f"map classes {list(classes)}: each class may appear once")
    return classes


def _check_width(road_width_m: float | None) -> None:
    if road_width_m is not None and not (road_width_m > 0 and math.isfinite(road_width_m)):
        raise InputError(f"road width must be a positive number of metres, got {road_width_m}")


def world_to_tile_px(xy: np.ndarray, x: float, y: float, yaw: float, grid: GridSpec) -> np.ndarray:
    """[N, 2] world metres -> [N, 2] continuous (u, v) pixels of the tile centred at (x, y, yaw)."""
    c, s = math.cos(yaw), math.sin(yaw)
    dx, dy = xy[:, 0] - x, xy[:, 1] - y
    f, l = c * dx + s * dy, -s * dx + c * dy
    return np.stack([grid.width / 2.0 - l / grid.mpp, grid.height / 2.0 - f / grid.mpp], -1)


def _fixed_point(uv: np.ndarray) -> np.ndarray:
    """Continuous (u, v) pixels -> cv2 fixed-point int32 drawing coordinates (integers at pixel centres)."""
    return np.round((uv - 0.5) * (1 << SHIFT)).astype(np.int32)


def _to_px(parts: list[np.ndarray], x: float, y: float, yaw: float, grid: GridSpec) -> list[np.ndarray]:
    """Transform many world coordinate arrays into tile pixels with one vectorised call."""
    if not parts:
        return []
    uv = world_to_tile_px(np.concatenate(parts), x, y, yaw, grid)
    return np.split(uv, np.cumsum([len(p) for p in parts])[:-1])


def _draw_lines(canvas: np.ndarray, lines: list[np.ndarray], x: float, y: float, yaw: float, grid: GridSpec):
    """Draw world polylines as 1 px, 8-connected cv2 lines (no antialiasing) at 1/16 px precision."""
    if lines:  # one transform and rounding for all vertices: per-line numpy calls dominate otherwise
        points = _fixed_point(world_to_tile_px(np.concatenate(lines), x, y, yaw, grid))
        parts = np.split(points, np.cumsum([len(line) for line in lines])[:-1])
        cv2.polylines(canvas, parts, False, 1, 1, cv2.LINE_8, SHIFT)


def _fill(
    canvas: np.ndarray, element_rings: list[list[np.ndarray]], x: float, y: float, yaw: float, grid: GridSpec
):
    """Set to 1 the pixels whose centres lie inside each element (even-odd over its rings: holes stay empty).

    cv2.fillPoly rounds span ends to the nearest pixel and fills inclusively, so it grows shapes by up
    to half a pixel (IoU ~0.9 against exact centre sampling for 10 px wide roads). Its fill is used as
    a near-superset: pixels whose 8 neighbours are all filled are inside; only the boundary band
    around the fill is decided exactly, by point-in-polygon tests (matplotlib) of the pixel centres.
    """
    counts = [len(r) for r in element_rings]
    rings_px = _to_px([ring for rings in element_rings for ring in rings], x, y, yaw, grid)
    height, width = canvas.shape
    kernel = np.ones((3, 3), np.uint8)
    start = 0
    for n in counts:  # one element at a time: overlapping buildings must not cancel under even-odd
        rings = rings_px[start : start + n]
        start += n
        lo = np.floor(np.min([r.min(0) for r in rings], 0)).astype(int) - 1
        hi = np.ceil(np.max([r.max(0) for r in rings], 0)).astype(int) + 1
        u0, v0 = max(lo[0], 0), max(lo[1], 0)
        u1, v1 = min(hi[0], width), min(hi[1], height)
        if u0 >= u1 or v0 >= v1:
            continue
        local = np.zeros((v1 - v0, u1 - u0), np.uint8)
        offset = np.array([u0, v0])
        cv2.fillPoly(local, [_fixed_point(r - offset) for r in rings], 1, cv2.LINE_8, SHIFT)
        inside = cv2.erode(local, kernel, borderType=cv2.BORDER_CONSTANT, borderValue=0).astype(bool)
        # Dilated too: vertices rounded to 1/16 px can leave a centre just inside the polygon unfilled.
        band_v, band_u = np.nonzero(cv2.dilate(local, kernel).astype(bool) & ~inside)
        if len(band_u):
            centres = np.stack([band_u + 0.5, band_v + 0.5], -1) + offset
            hit = np.zeros(len(centres), bool)
            for ring in rings:
                hit ^= MplPath(ring).contains_points(centres)
            inside[band_v[hit], band_u[hit]] = True
        canvas[v0:v1, u0:u1] |= inside.view(np.uint8)


def _outside(
    bounds: tuple[float, float, float, float] | None,
    x: float,
    y: float,
    yaw: float,
    grid: GridSpec,
    pad_m: float,
) -> bool:
    """Whether the tile's footprint (its bounding box, cheaply) misses ``bounds`` grown by ``pad_m``."""
    if bounds is None:
        return True
    c, s = abs(math.cos(yaw)), abs(math.sin(yaw))
    half_x = (c * grid.height_m + s * grid.width_m) / 2 + pad_m
    half_y = (s * grid.height_m + c * grid.width_m) / 2 + pad_m
    xmin, ymin, xmax, ymax = bounds
    return x + half_x < xmin or x - half_x > xmax or y + half_y < ymin or y - half_y > ymax


def rasterize_tile(
    source: OSMMap | MapIndex,
    x: float,
    y: float,
    yaw: float,
    grid: GridSpec,
    road_width_m: float | None = None,
    classes: tuple[str, ...] | list[str] = CLASSES,
) -> np.ndarray:
    """Draw the tile centred at world pose (x, y, yaw) directly from the vector map.

    Roads are 1 px polylines when ``road_width_m`` is None (HOLO's map input), otherwise buffered
    to that width in metres with round caps (5 m for the segmentation targets); the feature classes'
    lines likewise, 1 px or as bands of their class's width. Buildings and feature areas are filled
    with holes kept, feature points as discs of their class's size. A tile entirely outside the
    extract warns (``OutsideMapWarning``) and is zero.
    """
    return _rasterize(source, x, y, yaw, grid, road_width_m, _check_classes(classes))


def _rasterize(
    source: OSMMap | MapIndex,
    x: float,
    y: float,
    yaw: float,
    grid: GridSpec,
    road_width_m: float | None,
    classes: tuple[str, ...],
    warn: bool = True,
) -> np.ndarray:
    _check_width(road_width_m)
    index = source.index if isinstance(source, OSMMap) else source
    out = np.zeros((len(classes), grid.height, grid.width), np.uint8)
    pad = (road_width_m or 0.0) / 2.0
    if _outside(index.bounds, x, y, yaw, grid, pad):
        if warn:
            warnings.warn(
                f"tile at ({x:.1f}, {y:.1f}) m is entirely outside the map extract {index.bounds}; returning zeros",
                OutsideMapWarning,
                stacklevel=3,
            )
        return out
    road_ids, building_ids = index.query(x, y, yaw, grid, margin_m=pad + grid.mpp)
    for channel, name in enumerate(classes):
        canvas = out[channel]
        if name == "building":
            _fill(canvas, [index.building_rings[i] for i in building_ids], x, y, yaw, grid)
        elif name == "road" and road_width_m is None:
            _draw_lines(canvas, [index.road_coords[i] for i in road_ids], x, y, yaw, grid)
        elif name == "road":
            rings = index.road_polygon_rings(road_width_m)
            _fill(canvas, [rings[i] for i in road_ids], x, y, yaw, grid)
        else:
            ids = index.query_features(name, x, y, yaw, grid, margin_m=grid.mpp + 4.0)
            if class_geometry(name) == "line" and road_width_m is None:
                lines = index.feature_lines(name)
                _draw_lines(canvas, [lines[i] for i in ids], x, y, yaw, grid)
            else:
                rings = index.feature_rings(name, wide=road_width_m is not None)
                _fill(canvas, [rings[i] for i in ids], x, y, yaw, grid)
    return out


def _write_npz(f: BinaryIO, arrays: dict[str, np.ndarray]) -> None:
    """``np.savez_compressed`` into the open file ``f``, its archive closed even when a write fails (a
    full disk): numpy's is left to the garbage collector, which then writes into the closed file."""
    with zipfile.ZipFile(f, mode="w", compression=zipfile.ZIP_DEFLATED) as z:
        for name, arr in arrays.items():
            with z.open(f"{name}.npy", "w", force_zip64=True) as fid:
                np.lib.format.write_array(fid, np.asanyarray(arr), allow_pickle=False)


@dataclass(eq=False)
class CityRaster:
    """A whole map rasterized once, north-up, from which rotated tiles are cut with one affine warp.

    ``data`` is [H, W, K] uint8 coverage (0 = empty, 255 = full; channels interleaved, as cv2 warps
    them) of the area classes, i.e. ``classes`` without 1 px roads, at ``mpp`` metres per pixel,
    ``oversample`` (``build``) times finer than the tiles it was built for (``tile_mpp``); its top-left
    corner is at world (``x0``, ``y_top``). Coverage is the exact centre-sampled raster ``supersample``
    times finer again, area-averaged. A tile samples it bilinearly and thresholds at half coverage: the
    interpolated coverage crosses 1/2 close to the true edge, so edges land within a few hundredths of a
    tile pixel of direct rasterization.

    1 px lines (``road_width_m`` None: roads and the feature classes' lines) are kept as world lines
    (``lines``, per class) and drawn into each tile exactly as ``rasterize_tile`` draws them: a warped,
    thresholded 1 px band breaks up wherever the line falls between the raster's pixel centres.
    """

    data: np.ndarray
    mpp: float
    x0: float
    y_top: float
    classes: tuple[str, ...]
    road_width_m: float | None
    tile_mpp: float
    alignment: dict | None = None  # the map's Alignment fields, for provenance
    lines: dict[str, list[np.ndarray]] = field(default_factory=dict)  # per 1 px line class: [N, 2] metres

    def georeference(self) -> Alignment | None:
        """The ``Alignment`` of the map's metric frame to WGS84, None for a raster without one."""
        if not self.alignment:
            return None
        a = dict(self.alignment)
        for key in ("drift_deg", "offset_m"):
            if key in a:
                a[key] = tuple(float(v) for v in a[key])
        return Alignment(**a)

    def __post_init__(self) -> None:
        self._line_channels = {
            self.classes.index(name): name for name in _vector_classes(self.classes, self.road_width_m)
        }
        self._area_channels = [c for c in range(len(self.classes)) if c not in self._line_channels]
        self._line_trees = {
            name: shapely.STRtree([shapely.LineString(line) for line in self.lines.get(name, [])])
            for name in self._line_channels.values()
        }

    @classmethod
    def build(
        cls,
        source: OSMMap | MapIndex,
        mpp: float,
        road_width_m: float | None = None,
        margin_m: float = 8.0,
        classes: tuple[str, ...] | list[str] = CLASSES,
        oversample: int = 1,
        supersample: int = 4,
    ) -> CityRaster:
        """Rasterize the whole map for tiles of ``mpp`` m/px.

        1 px lines (``road_width_m`` None) are kept as vectors, not rasterized. ``margin_m`` pads the
        data bounds (at least half a road width is always added).
        """
        classes = _check_classes(classes)
        _check_width(road_width_m)
        if not (mpp > 0 and math.isfinite(mpp)) or oversample < 1 or supersample < 1:
            raise InputError(
                f"cache resolution must be positive: mpp={mpp}, over/supersample={oversample}/{supersample}"
            )
        index = source.index if isinstance(source, OSMMap) else source
        if index.bounds is None:
            raise InputError(f"map {index.map.source or ''} has no roads or buildings to rasterize")
        vector = _vector_classes(classes, road_width_m)
        areas = tuple(c for c in classes if c not in vector)
        stored = mpp / oversample
        pad = margin_m + (road_width_m or mpp) / 2.0 + mpp
        xmin, ymin, xmax, ymax = index.bounds
        width, height = (
            math.ceil((xmax - xmin + 2 * pad) / stored),
            math.ceil((ymax - ymin + 2 * pad) / stored),
        )
        x0, y_top = xmin - pad, ymax + pad
        if height * width * max(1, len(areas)) > MAX_RASTER_BYTES:
            raise InputError(
                f"a {width}x{height} px raster of the map at {mpp} m/px would take "
                f"{height * width * max(1, len(areas)) / 2**30:.1f} GiB (limit {MAX_RASTER_BYTES / 2**30:.0f} GiB): "
                "use a coarser resolution"
            )
        data = np.empty((height, width, len(areas)), np.uint8)
        # Rasterize in horizontal strips so that the supersampled raster never exists in full.
        rows = max(1, STRIP_PIXELS // (width * supersample * supersample))
        strips = range(0, height, rows) if areas else range(0)
        for r0 in progress_bar(strips, desc="rasterizing map", unit=" strips"):
            h = min(rows, height - r0)
            grid = GridSpec(h * supersample, width * supersample, stored / supersample)
            # A north-up raster is the heading-up tile with yaw = +pi/2.
            cx, cy = x0 + width * stored / 2, y_top - (r0 + h / 2) * stored
            fine = _rasterize(index, cx, cy, math.pi / 2, grid, road_width_m, areas, warn=False)
            for c in range(len(areas)):
                fine[c] *= 255
                data[r0 : r0 + h, :, c] = cv2.resize(fine[c], (width, h), interpolation=cv2.INTER_AREA)
        alignment = {k: v for k, v in vars(index.map.alignment).items() if not k.startswith("_")}
        lines = {
            name: list(index.road_coords) if name == "road" else index.feature_lines(name) for name in vector
        }
        return cls(data, stored, x0, y_top, classes, road_width_m, mpp, alignment, lines)

    @property
    def bounds(self) -> tuple[float, float, float, float]:
        """(xmin, ymin, xmax, ymax) world metres covered by the raster."""
        h, w = self.data.shape[:2]
        return self.x0, self.y_top - h * self.mpp, self.x0 + w * self.mpp, self.y_top

    def _warp_matrix(self, x: float, y: float, yaw: float, grid: GridSpec) -> np.ndarray:
        """2x3 map from tile pixel indices to raster pixel indices (cv2 WARP_INVERSE_MAP form)."""
        c, s, k = math.cos(yaw), math.sin(yaw), grid.mpp / self.mpp
        # Tile continuous (u, v) -> (f, l) -> world -> raster continuous (col, row), both at +0.5 centres:
        # col = (x + f c - l s - x0)/mpp, row = (y_top - y - f s - l c)/mpp, f = (H/2 - v) m, l = (W/2 - u) m.
        a = np.array([[s * k, -c * k], [c * k, s * k]])
        u0, v0 = grid.width / 2.0, grid.height / 2.0
        t = np.array([(x - self.x0) / self.mpp, (self.y_top - y) / self.mpp]) - a @ np.array([u0, v0])
        # Index coordinates are continuous minus 0.5 on both sides.
        t = t + a @ np.array([0.5, 0.5]) - 0.5
        return np.concatenate([a, t[:, None]], 1)

    def tile(self, x: float, y: float, yaw: float, grid: GridSpec) -> np.ndarray:
        """The tile centred at world pose (x, y, yaw): uint8 [C, H, W] of 0/1."""
        out = np.zeros((len(self.classes), grid.height, grid.width), np.uint8)
        self._draw_tile(out, x, y, yaw, grid)
        return out

    def tiles(self, poses: np.ndarray, grid: GridSpec) -> np.ndarray:
        """Tiles for [N, 3] poses (x, y, yaw): uint8 [N, C, H, W]."""
        poses = np.asarray(poses, dtype=np.float64).reshape(-1, 3)
        out = np.zeros((len(poses), len(self.classes), grid.height, grid.width), np.uint8)
        for i, (x, y, yaw) in enumerate(poses):
            self._draw_tile(out[i], x, y, yaw, grid)
        return out

    def _draw_tile(self, out: np.ndarray, x: float, y: float, yaw: float, grid: GridSpec) -> None:
        """Fill the zeroed [C, H, W] ``out``: area channels warped and thresholded, 1 px roads drawn."""
        if _outside(self.bounds, x, y, yaw, grid, 0.0):
            warnings.warn(
                f"tile at ({x:.1f}, {y:.1f}) m is entirely outside the cached map {self.bounds}; returning zeros",
                OutsideMapWarning,
                stacklevel=3,
            )
            return
        if self._area_channels:
            warped = cv2.warpAffine(
                self.data,
                self._warp_matrix(x, y, yaw, grid),
                (grid.width, grid.height),
                flags=cv2.INTER_LINEAR | cv2.WARP_INVERSE_MAP,
                borderMode=cv2.BORDER_CONSTANT,
                borderValue=0,
            )
            cv2.threshold(warped, 127, 1, cv2.THRESH_BINARY, dst=warped)  # half coverage -> 1
            out[self._area_channels] = warped.reshape(grid.height, grid.width, -1).transpose(2, 0, 1)
        if self._line_channels:
            # Envelopes only (no predicate): a line drawn needlessly lands outside the tile, so the
            # lines are those of rasterize_tile, which keeps only lines within a pixel of the tile.
            footprint = tile_footprint(x, y, yaw, grid, grid.mpp)
            for channel, name in self._line_channels.items():
                near = self._line_trees[name].query(footprint)
                _draw_lines(out[channel], [self.lines[name][i] for i in near], x, y, yaw, grid)

    def save(self, path: str | os.PathLike) -> None:
        """Write the cache to ``path`` (compressed .npz) atomically."""
        meta = {
            "version": CACHE_VERSION,
            "shape": list(self.data.shape),
            "mpp": self.mpp,
            "x0": self.x0,
            "y_top": self.y_top,
            "classes": list(self.classes),
            "road_width_m": self.road_width_m,
            "tile_mpp": self.tile_mpp,
            "alignment": self.alignment,
        }
        arrays = {"data": self.data, "meta": np.array(json.dumps(meta))}
        for name, lines in self.lines.items():  # each class's 1 px lines, concatenated, with their ends
            arrays[f"lines_{name}_xy"] = np.concatenate(lines) if lines else np.zeros((0, 2))
            arrays[f"lines_{name}_ends"] = np.cumsum([len(line) for line in lines], dtype=np.int64)
        atomic_write(Path(path), lambda f: _write_npz(f, arrays))

    @classmethod
    def load(cls, path: str | os.PathLike) -> CityRaster:
        """Read a cache written by ``save``; a missing, foreign or damaged file raises ``InputError``."""
        path = Path(path)
        try:
            with np.load(path, allow_pickle=False) as z:
                meta = json.loads(str(z["meta"]))
                version, shape = meta.get("version"), meta.get("shape")
                if version == CACHE_VERSION:  # older files lack arrays: report their version instead
                    data = z["data"]
                    vector = _vector_classes(tuple(meta["classes"]), meta["road_width_m"])
                    line_arrays = {n: (z[f"lines_{n}_xy"], z[f"lines_{n}_ends"]) for n in vector}
            fields = (
                meta["mpp"],
                meta["x0"],
                meta["y_top"],
                meta["classes"],
                meta["road_width_m"],
                meta["tile_mpp"],
            )
        except FileNotFoundError:
            raise InputError(f"{path}: no such map cache") from None
        except (OSError, ValueError, KeyError, TypeError, AttributeError, zipfile.BadZipFile) as exc:
            raise InputError(f"{path}: not a holo map cache ({type(exc).__name__}: {exc})") from None
        if version != CACHE_VERSION:
            raise InputError(f"{path}: map cache version {version} is not {CACHE_VERSION}; rebuild it")
        if data.dtype != np.uint8 or list(data.shape) != shape:
            raise InputError(
                f"{path}: map cache raster {data.dtype}{list(data.shape)} does not match {shape}"
            )
        lines = {}
        for name, (xy, ends) in line_arrays.items():
            if xy.shape != (ends[-1] if len(ends) else 0, 2):
                raise InputError(f"{path}: map cache {name} lines {xy.shape} do not match their ends")
            lines[name] = np.split(xy, ends[:-1]) if len(ends) else []
        mpp, x0, y_top, classes, road_width_m, tile_mpp = fields
        return cls(
            data,
            float(mpp),
            float(x0),
            float(y_top),
            tuple(classes),
            road_width_m,
            float(tile_mpp),
            meta.get("alignment"),
            lines,
        )


def _vector_classes(classes: tuple[str, ...], road_width_m: float | None) -> tuple[str, ...]:
    """The classes a raster keeps as 1 px vector lines: every line class when lines are 1 px wide."""
    return tuple(c for c in classes if road_width_m is None and class_geometry(c) == "line")
