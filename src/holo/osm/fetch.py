"""Download the roads and buildings of an area from the Overpass API as an .osm (XML) file.

``fetch_osm(bbox, out)`` posts one Overpass QL query (the drivable ``highway`` classes holo keeps and
every building, with their nodes), streams the reply with a size guard, retries timeouts, 429 and 5xx
replies with exponential backoff, checks that the body is a complete OSM document, and writes it
atomically. ``KNOWN_AREAS`` holds the bounding boxes of the four nuScenes maps.
"""

from __future__ import annotations

import http.client
import math
import time
import urllib.error
import urllib.parse
import urllib.request
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

from holo.errors import InputError
from holo.osm.align import NUSCENES_ORIGINS
from holo.osm.raster import atomic_write
from holo.osm.reader import DEFAULT_ROAD_CLASSES

#: The public Overpass endpoint (``--url`` picks a mirror or a local server).
OVERPASS_URL = "https://overpass-api.de/api/interpreter"
#: Replies worth another try: rate limiting and server-side failures.
RETRY_STATUS = frozenset({429, 500, 502, 503, 504})

#: nuScenes map-expansion canvases (height north x width east, metres) about their reference origins
#: (the map frame's (0, 0)); the sizes used by the devkit's map API, as quoted in public code.
NUSCENES_MAP_SIZE_M: dict[str, tuple[float, float]] = {
    "boston-seaport": (2118.1, 2979.5),
    "singapore-onenorth": (2025.0, 1585.6),
    "singapore-hollandvillage": (2922.9, 2808.3),
    "singapore-queenstown": (3687.1, 3228.6),
}
#: Margin around a map (metres): a heading-up tile at the map's edge reaches ~90 m beyond it.
AREA_MARGIN_M = 200.0
#: WGS84 semi-major axis, for the small-area metres -> degrees conversion of the bounding boxes.
EARTH_RADIUS_M = 6_378_137.0


@dataclass(frozen=True)
class BBox:
    """South, west, north, east in degrees (Overpass' order)."""

    south: float
    west: float
    north: float
    east: float

    def __post_init__(self) -> None:
        vals = (self.south, self.west, self.north, self.east)
        if not all(math.isfinite(v) for v in vals):
            raise InputError(f"bounding box values must be finite, got {vals}")
        if not (-90 <= self.south < self.north <= 90 and -180 <= self.west < self.east <= 180):
            raise InputError(
                f"bounding box must be S,W,N,E with S < N in [-90, 90] and W < E in [-180, 180], got {vals}"
            )

    @classmethod
    def parse(cls, text: str) -> BBox:
        try:
            s, w, n, e = (float(v) for v in text.split(","))
        except ValueError:
            raise InputError(f"--bbox must be S,W,N,E in degrees, got {text!r}") from None
        return cls(s, w, n, e)

    @classmethod
    def around(
        cls, lat: float, lon: float, south_m: float, west_m: float, north_m: float, east_m: float
    ) -> BBox:
        """The box reaching the given distances (metres) from (lat, lon): a local spherical approximation,
        accurate to well under a metre over a few kilometres."""
        dlat = math.degrees(1.0 / EARTH_RADIUS_M)
        dlon = dlat / math.cos(math.radians(lat))
        return cls(lat - south_m * dlat, lon - west_m * dlon, lat + north_m * dlat, lon + east_m * dlon)

    def area_km2(self) -> float:
        lat = math.radians((self.south + self.north) / 2)
        h = math.radians(self.north - self.south) * EARTH_RADIUS_M
        w = math.radians(self.east - self.west) * EARTH_RADIUS_M * math.cos(lat)
        return h * w / 1e6


def known_area(name: str) -> BBox:
    """The bounding box of a nuScenes map (its canvas plus ``AREA_MARGIN_M``)."""
    if name not in NUSCENES_MAP_SIZE_M:
        raise InputError(f"unknown location {name!r}; known: {', '.join(sorted(NUSCENES_MAP_SIZE_M))}")
    lat, lon = NUSCENES_ORIGINS[name]
    h, w = NUSCENES_MAP_SIZE_M[name]
    m = AREA_MARGIN_M
    return BBox.around(lat, lon, m, m, h + m, w + m)


def overpass_query(bbox: BBox, timeout_s: int) -> str:
    """Overpass QL: holo's drivable roads and all buildings (ways and multipolygons) with their nodes."""
    box = f"({bbox.south:.7f},{bbox.west:.7f},{bbox.north:.7f},{bbox.east:.7f})"
    roads = "|".join(DEFAULT_ROAD_CLASSES)
    return (
        f"[out:xml][timeout:{timeout_s}];"
        f'(way["highway"~"^({roads})$"]{box};way["building"]{box};relation["building"]{box};);'
        "(._;>;);out body;"
    )


def fetch_osm(
    bbox: BBox,
    out: str | Path,
    url: str = OVERPASS_URL,
    timeout_s: float = 180.0,
    retries: int = 4,
    backoff_s: float = 5.0,
    max_bytes: int = 512 * 2**20,
    max_area_km2: float = 100.0,
    sleep: Callable[[float], None] = time.sleep,
    log: Callable[[str], None] = print,
) -> Path:
    """Download ``bbox`` to ``out`` (.osm XML); returns ``out``. Errors name the URL and what failed."""
    out = Path(out)
    if not bbox.area_km2() <= max_area_km2:  # NaN compares false: refused too
        raise InputError(
            f"bounding box covers {bbox.area_km2():.0f} km², more than the {max_area_km2:g} km² allowed "
            "(split it, or raise --max-area-km2)"
        )
    body = urllib.parse.urlencode({"data": overpass_query(bbox, int(timeout_s))}).encode()
    last, data = "", None
    for attempt in range(retries + 1):
        if attempt:
            wait = backoff_s * 2 ** (attempt - 1)
            log(f"osm fetch: {last}; retrying in {wait:g} s ({attempt}/{retries})")
            sleep(wait)
        try:
            data = _download(url, body, timeout_s, max_bytes)
            if b"<osm" in data[:2048] and not data.rstrip().endswith(b"</osm>"):
                raise _Retry(f"truncated reply ({len(data)} bytes, no closing </osm>)")
            break
        except _Retry as exc:
            last, data = str(exc), None
    if data is None:
        raise InputError(f"{url}: giving up after {retries + 1} attempts: {last}")
    _check_osm(data, url)
    atomic_write(out, lambda f: f.write(data))
    return out


class _Retry(Exception):
    """A failure worth another attempt (timeout, connection error, 429 or 5xx)."""


def _download(url: str, body: bytes, timeout_s: float, max_bytes: int) -> bytes:
    req = urllib.request.Request(url, data=body, headers={"User-Agent": "holo-osm-fetch"})
    try:
        with urllib.request.urlopen(req, timeout=timeout_s) as reply:
            length = reply.headers.get("Content-Length")
            if length is not None and int(length) > max_bytes:
                raise InputError(
                    f"{url}: the reply would be {int(length) / 2**20:.0f} MiB, over the size limit"
                )
            chunks, size = [], 0
            while chunk := reply.read(1 << 20):
                size += len(chunk)
                if size > max_bytes:
                    raise InputError(
                        f"{url}: the reply exceeds the size limit of {max_bytes / 2**20:.0f} MiB"
                    )
                chunks.append(chunk)
            data = b"".join(chunks)
            if length is not None and len(data) != int(length):
                raise _Retry(f"truncated reply ({len(data)} of {length} bytes)")
            return data
    except urllib.error.HTTPError as exc:
        if exc.code in RETRY_STATUS:
            raise _Retry(f"HTTP {exc.code} {exc.reason}") from exc
        raise InputError(f"{url}: HTTP {exc.code} {exc.reason}") from exc
    except http.client.HTTPException as exc:  # e.g. IncompleteRead: the connection closed early
        raise _Retry(f"{type(exc).__name__}: {exc}") from exc
    except (TimeoutError, ConnectionError, urllib.error.URLError) as exc:
        reason = getattr(exc, "reason", exc)
        raise _Retry(f"{type(reason).__name__}: {reason}") from exc


def _check_osm(data: bytes, url: str) -> None:
    """OSM XML with at least one way (completeness is checked, and retried, in ``fetch_osm``);
    Overpass reports its own errors in a remark."""
    if b"<osm" not in data[:2048]:
        raise InputError(f"{url}: the reply is not OSM XML (starts with {data[:80]!r})")
    if b"<remark>" in data[-4096:] and b"runtime error" in data[-4096:]:
        remark = data[data.rfind(b"<remark>") + 8 : data.rfind(b"</remark>")].decode(errors="replace").strip()
        raise InputError(f"{url}: Overpass error: {remark[:300]}")
    if b"<way" not in data:
        raise InputError(f"{url}: the reply holds no roads or buildings (empty area?)")
