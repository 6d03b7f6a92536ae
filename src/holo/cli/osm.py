"""``holo osm``: inspect OSM extracts, draw map tiles, build city-scale tile caches."""

from __future__ import annotations

import argparse
import logging
import math
from pathlib import Path
from typing import TYPE_CHECKING

from holo.cli.args import count, positive
from holo.errors import InputError
from holo.osm.classes import ALL_CLASSES, CLASSES, DEFAULT_ROAD_CLASSES

log = logging.getLogger(__name__)

if TYPE_CHECKING:  # the readers, numpy and OpenCV load when a command runs, not to parse its arguments
    import numpy as np

    from holo.geometry import GridSpec

#: PNG colours (RGB) of the classes, drawn in this order over a white background (areas first).
_COLOURS = {
    "green": (170, 215, 150),
    "parking": (215, 205, 230),
    "building": (160, 160, 160),
    "footway": (230, 150, 60),
    "barrier": (110, 70, 40),
    "road": (200, 40, 40),
    "crossing": (40, 40, 200),
    "tree": (30, 120, 40),
    "pole": (0, 0, 0),
}


def _pair(text: str, what: str) -> tuple[float, float]:
    try:
        a, b = (float(v) for v in text.split(","))
    except ValueError:
        raise InputError(f"{what} must be two comma-separated numbers, got {text!r}") from None
    if not (math.isfinite(a) and math.isfinite(b)):
        raise InputError(f"{what} must be finite, got {text!r}")
    return a, b


def _names(text: str) -> tuple[str, ...]:
    return tuple(v.strip() for v in text.split(",") if v.strip())


def _read(args: argparse.Namespace):
    from holo.osm import read_osm, resolve_origin

    alignment = None if args.origin is None else resolve_origin(args.origin)
    if args.offset_m is not None:
        if alignment is None:
            raise InputError("--offset-m needs --origin")
        alignment = alignment.with_offset(_pair(args.offset_m, "--offset-m"))
    return read_osm(
        args.file, alignment, road_classes=_names(args.road_classes) if args.road_classes else None
    )


def _info(args: argparse.Namespace) -> int:
    import numpy as np

    osm = _read(args)
    st = osm.stats
    a = osm.alignment
    print(f"file:       {args.file} ({Path(args.file).stat().st_size / 1e6:.2f} MB)")
    print(f"elements:   {st.nodes} nodes, {st.ways} ways, {st.relations} relations")
    print(
        f"roads:      {st.roads} ({', '.join(f'{k} {v}' for k, v in sorted(st.roads_by_class.items())) or 'none'})"
    )
    print(
        f"buildings:  {st.buildings} ({st.buildings_from_ways} ways, {st.buildings_from_relations} multipolygons)"
    )
    features = ", ".join(f"{k} {v}" for k, v in st.features_by_class.items()) or "none"
    print(f"features:   {sum(st.features_by_class.values())} ({features})")
    print(
        f"dropped:    {st.dropped_missing_nodes} ways with missing nodes, {st.dropped_unclosed} unclosed building ways, "
        f"{st.dropped_incomplete_relations} incomplete multipolygons, {st.dropped_features} feature ways; skipped "
        f"{st.skipped_underground + st.skipped_features_underground} underground"
    )
    print(
        f"origin:     {a.name} (lat {a.lat0:.7f}, lon {a.lon0:.7f}){' UTM zone ' + str(a.utm_zone) if a.utm_zone else ''}"
    )
    if osm.bounds is None:
        print("bbox:       empty")
    else:
        xmin, ymin, xmax, ymax = osm.bounds
        (lon0, lat0), (lon1, lat1) = osm.alignment.unproject(np.array([[xmin, ymin], [xmax, ymax]]))
        print(
            f"bbox (m):   x {xmin:.1f} .. {xmax:.1f}, y {ymin:.1f} .. {ymax:.1f} ({xmax - xmin:.0f} x {ymax - ymin:.0f} m)"
        )
        print(f"bbox (deg): lat {lat0:.6f} .. {lat1:.6f}, lon {lon0:.6f} .. {lon1:.6f}")
    print(
        f"classes:    tile channels {', '.join(CLASSES)} (and any of {', '.join(ALL_CLASSES[2:])}); "
        f"road classes {', '.join(args.road_classes_used)}"
    )
    return 0


def _grid(args: argparse.Namespace) -> GridSpec:
    from holo.geometry import GridSpec

    try:
        return GridSpec.from_extent(args.size_m, args.size_m, args.mpp)
    except ValueError as exc:
        raise InputError(f"--size-m {args.size_m} / --mpp {args.mpp}: {exc}") from None


def _png(tile: np.ndarray, classes: tuple[str, ...]) -> bytes:
    import cv2
    import numpy as np

    rgb = np.full((*tile.shape[1:], 3), 255, np.uint8)
    for name in _COLOURS:
        if name in classes:
            rgb[tile[classes.index(name)].astype(bool)] = _COLOURS[name]
    ok, buf = cv2.imencode(".png", rgb[..., ::-1])
    if not ok:
        raise InputError("could not encode the PNG")
    return buf.tobytes()


def _rasterize(args: argparse.Namespace) -> int:
    import numpy as np

    from holo.files import atomic_write
    from holo.osm import rasterize_tile

    out = Path(args.out)
    if out.suffix.lower() not in (".npy", ".png"):
        raise InputError(f"--out {out}: expected a .npy or .png file name")
    grid = _grid(args)
    x, y = _pair(args.center, "--center")
    if not math.isfinite(args.yaw):
        raise InputError(f"--yaw must be a finite number of degrees, got {args.yaw}")
    classes = _names(args.classes)
    osm = _read(args)
    tile = rasterize_tile(osm, x, y, math.radians(args.yaw), grid, args.road_width_m, classes)
    if out.suffix.lower() == ".npy":
        atomic_write(out, lambda f: np.save(f, tile))
    else:
        data = _png(tile, classes)
        atomic_write(out, lambda f: f.write(data))
    counts = ", ".join(
        f"{c} {int(n)} px" for c, n in zip(classes, tile.reshape(len(classes), -1).sum(1), strict=True)
    )
    log.info(f"wrote {out}: [{len(classes)}, {grid.height}, {grid.width}] uint8 ({counts})")
    return 0


def _cache(args: argparse.Namespace) -> int:
    from holo.osm import CityRaster

    osm = _read(args)
    raster = CityRaster.build(osm, args.mpp, args.road_width_m, classes=_names(args.classes))
    raster.save(args.out)
    h, w, c = raster.data.shape
    log.info(
        f"wrote {args.out}: {c} x {h} x {w} px at {raster.mpp} m/px, bounds {tuple(round(b, 1) for b in raster.bounds)}"
    )
    return 0


def _common(p: argparse.ArgumentParser, origin_required: bool) -> None:
    p.add_argument("file", help="OSM extract (.osm, .osm.bz2, .osm.pbf)")
    p.add_argument(
        "--origin",
        required=origin_required,
        help="LAT,LON or a built-in city (nuScenes map name or Argoverse 2 city code)"
        + ("" if origin_required else "; default: the centre of the data"),
    )
    p.add_argument("--offset-m", metavar="DX,DY", help="constant offset added after projection, metres")
    p.add_argument(
        "--road-classes",
        metavar="A,B,...",
        help=f"highway classes kept (default {','.join(DEFAULT_ROAD_CLASSES)})",
    )


def register(subparsers: argparse._SubParsersAction) -> None:
    parser = subparsers.add_parser("osm", help="inspect OSM extracts and rasterize map tiles")
    sub = parser.add_subparsers(dest="osm_command", metavar="ACTION", required=True)

    info = sub.add_parser("info", help="element counts, bounding box and classes of an OSM file")
    _common(info, origin_required=False)
    info.set_defaults(func=lambda a: _info(_with_classes(a)))

    ras = sub.add_parser("rasterize", help="draw one heading-up tile to .npy ([C, H, W] uint8 0/1) or .png")
    _common(ras, origin_required=True)
    ras.add_argument(
        "--center", required=True, metavar="X,Y", help="tile centre in the dataset frame, metres"
    )
    ras.add_argument(
        "--yaw",
        type=float,
        default=90.0,
        help="heading, degrees counter-clockwise from east (default %(default)s: north-up)",
    )
    ras.add_argument("--size-m", type=float, default=128.0, help="tile side, metres (default %(default)s)")
    ras.add_argument("--mpp", type=float, default=0.5, help="metres per pixel (default %(default)s)")
    ras.add_argument(
        "--road-width-m", type=float, default=None, help="road width in metres (default: 1 px lines)"
    )
    ras.add_argument("--classes", default=",".join(CLASSES), help="channels, in order")
    ras.add_argument("--out", required=True, help="output .npy or .png")
    ras.set_defaults(func=_rasterize)

    cache = sub.add_parser("cache", help="rasterize a whole extract once into a tile cache (.npz)")
    _common(cache, origin_required=True)
    cache.add_argument(
        "--mpp", type=float, default=0.5, help="metres per pixel of the tiles to serve (default %(default)s)"
    )
    cache.add_argument(
        "--road-width-m", type=float, default=None, help="road width in metres (default: 1 px)"
    )
    cache.add_argument("--classes", default=",".join(CLASSES), help="channels, in order")
    cache.add_argument("--out", required=True, help="output .npz")
    cache.set_defaults(func=_cache)

    fetch = sub.add_parser("fetch", help="download roads and buildings of an area from the Overpass API")
    where = fetch.add_mutually_exclusive_group(required=True)
    where.add_argument(
        "--location",
        help="a nuScenes map (boston-seaport, singapore-onenorth, ...) or an Argoverse 2 city (ATX, DTW, MIA, "
        "PAO, PIT, WDC; needs --av2-root)",
    )
    where.add_argument("--bbox", metavar="S,W,N,E", help="bounding box in degrees")
    fetch.add_argument(
        "--av2-root",
        help="Argoverse 2 dataroot whose logs in the --location city set the area (their poses + 200 m)",
    )
    fetch.add_argument("--out", required=True, help="output .osm (XML) file, written atomically")
    fetch.add_argument("--url", default=None, help="Overpass interpreter URL (default: overpass-api.de)")
    fetch.add_argument(
        "--timeout", type=positive(3600.0), default=180.0, help="seconds per attempt (default %(default)s)"
    )
    fetch.add_argument(
        "--retries", type=count(0, 100), default=4, help="retries after a failure (default %(default)s)"
    )
    fetch.add_argument(
        "--max-mb", type=positive(1e5), default=512.0, help="largest reply accepted (default %(default)s)"
    )
    fetch.add_argument(
        "--max-area-km2", type=positive(), default=100.0, help="largest area asked for (default %(default)s)"
    )
    fetch.set_defaults(func=_fetch)


def _fetch_area(args: argparse.Namespace, known_area, bbox_type):
    from holo.osm.align import AV2_ORIGINS

    if args.bbox:
        if args.av2_root:
            raise InputError("--av2-root goes with --location CITY, not with --bbox")
        return bbox_type.parse(args.bbox)
    city = args.location.strip().upper()
    if city in AV2_ORIGINS:
        if not args.av2_root:
            raise InputError(
                f"--location {args.location}: an Argoverse 2 city's area is read from the logs, pass --av2-root DIR"
            )
        from holo.data.av2 import AV2Adapter

        return AV2Adapter(args.av2_root).city_area(city)
    if args.av2_root:
        raise InputError(f"--av2-root needs an Argoverse 2 city as --location ({', '.join(AV2_ORIGINS)})")
    return known_area(args.location)


def _fetch(args: argparse.Namespace) -> int:
    from holo.osm.fetch import OVERPASS_URL, BBox, fetch_osm, known_area

    bbox = _fetch_area(args, known_area, BBox)
    out = fetch_osm(
        bbox,
        args.out,
        url=args.url or OVERPASS_URL,
        timeout_s=args.timeout,
        retries=args.retries,
        max_bytes=int(args.max_mb * 2**20),
        max_area_km2=args.max_area_km2,
    )
    log.info(
        f"wrote {out} ({out.stat().st_size / 2**20:.1f} MiB): {bbox.south:.5f},{bbox.west:.5f},{bbox.north:.5f},{bbox.east:.5f}"
    )
    return 0


def _with_classes(args: argparse.Namespace) -> argparse.Namespace:
    args.road_classes_used = _names(args.road_classes) if args.road_classes else DEFAULT_ROAD_CLASSES
    return args
