"""WGS84 <-> local East-North-Up (ENU) frames about an origin, computed by PROJ (pyproj).

The conversion chains geodetic (lat, lon, ellipsoidal height) -> ECEF -> topocentric ENU with
PROJ's ``cart`` and ``topocentric`` operations, so no geodesy formula is hand-written here.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from pyproj import Transformer


@dataclass(frozen=True)
class LocalENU:
    """A local tangent-plane frame: x east, y north, z up, in metres, about (lat0, lon0, alt0)."""

    lat0: float
    lon0: float
    alt0: float = 0.0
    _fwd: Transformer = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        if not (-90.0 <= self.lat0 <= 90.0) or not (-180.0 <= self.lon0 <= 180.0):
            raise ValueError(
                f"origin ({self.lat0}, {self.lon0}) is not a valid latitude/longitude in degrees"
            )
        pipeline = (
            "+proj=pipeline +step +proj=unitconvert +xy_in=deg +xy_out=rad "
            "+step +proj=cart +ellps=WGS84 "
            f"+step +proj=topocentric +ellps=WGS84 +lat_0={self.lat0!r} +lon_0={self.lon0!r} +h_0={self.alt0!r}"
        )
        object.__setattr__(self, "_fwd", Transformer.from_pipeline(pipeline))

    def to_enu(self, lat: np.ndarray, lon: np.ndarray, alt: np.ndarray | float = 0.0) -> np.ndarray:
        """Geodetic degrees (and ellipsoidal height in m) -> ENU metres, shape [..., 3]."""
        lat, lon = np.asarray(lat, dtype=np.float64), np.asarray(lon, dtype=np.float64)
        alt = np.broadcast_to(np.asarray(alt, dtype=np.float64), lat.shape)
        e, n, u = self._fwd.transform(lon, lat, alt)
        return np.stack(np.broadcast_arrays(e, n, u), axis=-1)

    def to_geodetic(self, e: np.ndarray, n: np.ndarray, u: np.ndarray | float = 0.0) -> np.ndarray:
        """ENU metres -> (lat, lon, alt) in degrees and metres, shape [..., 3]."""
        e, n = np.asarray(e, dtype=np.float64), np.asarray(n, dtype=np.float64)
        u = np.broadcast_to(np.asarray(u, dtype=np.float64), e.shape)
        lon, lat, alt = self._fwd.transform(e, n, u, direction="INVERSE")
        return np.stack(np.broadcast_arrays(lat, lon, alt), axis=-1)

    def to_enu_2d(self, lat: np.ndarray, lon: np.ndarray) -> np.ndarray:
        """Geodetic degrees -> ENU east/north metres on the origin's height, shape [..., 2]."""
        return self.to_enu(lat, lon, self.alt0)[..., :2]
