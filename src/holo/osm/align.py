"""Alignment of OSM longitude/latitude to a dataset's metric frame (x east, y north, metres).

Three kinds of frame are built in:

- nuScenes maps: a local ENU tangent plane about the map's reference origin (nuscenes-devkit
  ``scripts/export_poses.py``), after HOLO's hand-tuned per-city OSM drift (degrees added to the OSM
  latitude/longitude before projecting; values from the authors, see docs/osm.md).
- Argoverse 2 cities: UTM easting/northing minus the UTM coordinates of the city origin (``av2``
  ``geometry/utm.py``). These axes are UTM grid axes, not true east/north.
- Any other origin given as latitude/longitude: a local ENU tangent plane about it.

A constant offset in metres (user-supplied) is added after projection in every case.
"""

from __future__ import annotations

import math
import re
from dataclasses import dataclass, replace
from functools import cached_property

import numpy as np
from pyproj import Transformer

from holo.errors import InputError
from holo.geometry import LocalENU

#: nuScenes map reference origins (lat, lon), nuscenes-devkit scripts/export_poses.py.
NUSCENES_ORIGINS: dict[str, tuple[float, float]] = {
    "boston-seaport": (42.336849169438615, -71.05785369873047),
    "singapore-onenorth": (1.2882100868743724, 103.78475189208984),
    "singapore-hollandvillage": (1.2993652317780957, 103.78217697143555),
    "singapore-queenstown": (1.2782562240223188, 103.76741409301758),
}

#: HOLO's per-city OSM drift (dlat, dlon) in degrees, added to OSM coordinates before projecting.
NUSCENES_DRIFT_DEG: dict[str, tuple[float, float]] = {
    "boston-seaport": (2e-5, -3e-5),
    "singapore-onenorth": (1.2e-4, 0.0),
    "singapore-queenstown": (1.2e-4, 0.0),
    "singapore-hollandvillage": (1.1e-4, 0.0),
}

#: Argoverse 2 city origins (lat, lon) and UTM zones (northern hemisphere), av2 geometry/utm.py.
AV2_ORIGINS: dict[str, tuple[float, float]] = {
    "ATX": (30.27464237939507, -97.7404457407424),
    "DTW": (42.29993066912924, -83.17555750783717),
    "MIA": (25.77452579915163, -80.19656914449405),
    "PAO": (37.416065, -122.13571963362166),
    "PIT": (40.44177902989321, -80.01294377242584),
    "WDC": (38.889377, -77.0355047439081),
}
AV2_UTM_ZONES: dict[str, int] = {"ATX": 14, "DTW": 17, "MIA": 17, "PAO": 10, "PIT": 17, "WDC": 18}

KNOWN_ORIGINS: tuple[str, ...] = (*NUSCENES_ORIGINS, *AV2_ORIGINS)

_LATLON = re.compile(
    r"^\s*([-+]?\d+(?:\.\d*)?(?:[eE][-+]?\d+)?)\s*,\s*([-+]?\d+(?:\.\d*)?(?:[eE][-+]?\d+)?)\s*$"
)


@dataclass(frozen=True)
class Alignment:
    """How OSM (lon, lat) degrees map to a dataset's metric (x, y) frame.

    ``drift_deg`` (dlat, dlon) is added to the OSM coordinates before projecting; ``offset_m``
    (dx, dy) is added to the projected metres. ``utm_zone`` selects UTM-minus-origin (Argoverse 2)
    instead of a local ENU tangent plane about (lat0, lon0).
    """

    name: str
    lat0: float
    lon0: float
    drift_deg: tuple[float, float] = (0.0, 0.0)
    offset_m: tuple[float, float] = (0.0, 0.0)
    utm_zone: int | None = None

    def __post_init__(self) -> None:
        if not (-90.0 <= self.lat0 <= 90.0 and -180.0 <= self.lon0 <= 180.0):
            raise InputError(
                f"origin ({self.lat0}, {self.lon0}) is not a valid latitude, longitude in degrees"
            )
        if not all(math.isfinite(v) for v in (*self.drift_deg, *self.offset_m)):
            raise InputError(
                f"alignment '{self.name}': drift {self.drift_deg} / offset {self.offset_m} not finite"
            )

    @cached_property
    def _utm(self) -> tuple[Transformer, np.ndarray]:
        tr = Transformer.from_crs("EPSG:4326", f"EPSG:{32600 + int(self.utm_zone)}", always_xy=True)
        return tr, np.array(tr.transform(self.lon0, self.lat0))

    @cached_property
    def _enu(self) -> LocalENU:
        return LocalENU(self.lat0, self.lon0)

    def project(self, lon: np.ndarray, lat: np.ndarray) -> np.ndarray:
        """Longitude/latitude degrees (arrays of one shape) -> [..., 2] dataset metres (x, y)."""
        lat = np.asarray(lat, dtype=np.float64) + self.drift_deg[0]
        lon = np.asarray(lon, dtype=np.float64) + self.drift_deg[1]
        if self.utm_zone is None:
            xy = self._enu.to_enu_2d(lat, lon)
        else:
            tr, origin = self._utm
            xy = np.stack(tr.transform(lon, lat), -1) - origin
        return xy + np.asarray(self.offset_m)

    def unproject(self, xy: np.ndarray) -> np.ndarray:
        """[..., 2] dataset metres -> [..., 2] (lon, lat) degrees (inverse of ``project``)."""
        xy = np.asarray(xy, dtype=np.float64) - np.asarray(self.offset_m)
        if self.utm_zone is None:
            lat, lon = np.moveaxis(
                self._enu.to_geodetic(xy[..., 0], xy[..., 1], self._enu.alt0)[..., :2], -1, 0
            )
        else:
            tr, origin = self._utm
            lon, lat = tr.transform(xy[..., 0] + origin[0], xy[..., 1] + origin[1], direction="INVERSE")
        return np.stack([np.asarray(lon) - self.drift_deg[1], np.asarray(lat) - self.drift_deg[0]], -1)

    def with_offset(self, offset_m: tuple[float, float]) -> Alignment:
        """The same alignment with a constant metric offset (dx, dy) added after projection."""
        return replace(self, offset_m=(float(offset_m[0]), float(offset_m[1])))


def resolve_origin(
    spec: str | tuple[float, float] | Alignment, offset_m: tuple[float, float] | None = None
) -> Alignment:
    """A built-in origin name, "LAT,LON", a (lat, lon) tuple or an ``Alignment`` -> ``Alignment``.

    Names: the nuScenes maps (``boston-seaport``, ``singapore-onenorth``, ``singapore-hollandvillage``,
    ``singapore-queenstown``, drift included) and the Argoverse 2 cities (``ATX``, ``DTW``, ``MIA``,
    ``PAO``, ``PIT``, ``WDC``; case-insensitive). Anything else raises ``InputError``.
    """
    if isinstance(spec, Alignment):
        alignment = spec
    elif isinstance(spec, str):
        key = spec.strip()
        if key.lower() in NUSCENES_ORIGINS:
            key = key.lower()
            alignment = Alignment(key, *NUSCENES_ORIGINS[key], drift_deg=NUSCENES_DRIFT_DEG[key])
        elif key.upper() in AV2_ORIGINS:
            key = key.upper()
            alignment = Alignment(key, *AV2_ORIGINS[key], utm_zone=AV2_UTM_ZONES[key])
        elif m := _LATLON.match(key):
            lat, lon = float(m.group(1)), float(m.group(2))
            alignment = Alignment(f"{lat},{lon}", lat, lon)
        else:
            raise InputError(
                f"unknown origin {spec!r}: give LAT,LON in degrees or one of {', '.join(KNOWN_ORIGINS)}"
            )
    else:
        try:
            lat, lon = (float(v) for v in spec)
        except (TypeError, ValueError):
            raise InputError(f"origin {spec!r} is not a (lat, lon) pair of numbers") from None
        alignment = Alignment(f"{lat},{lon}", lat, lon)
    return alignment if offset_m is None else alignment.with_offset(offset_m)
