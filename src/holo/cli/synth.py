"""``holo synth``: render a synthetic nuScenes (or Argoverse 2) dataset from an OSM extract or a procedural city."""

from __future__ import annotations

import argparse
import importlib
import logging
import re
from dataclasses import replace

from holo.cli.args import count, fraction, non_negative, positive
from holo.errors import HoloError, InputError

log = logging.getLogger(__name__)

#: Dataset layouts ``--format`` writes, with the default ``--image-size`` (width, height) of each.
FORMATS = ("nuscenes", "av2")
DEFAULT_RESOLUTION = {"nuscenes": (800, 450), "av2": (512, 388)}
#: What rendering imports beyond holo's core dependencies: the optional extra ``holo[synth]``.
SYNTH_MODULES = ("trimesh", "embreex", "networkx")
#: ``holo.synth.procedural.PRESETS``' names, here so that ``--help`` imports no geometry library.
PRESET_NAMES = ("dense", "us-grid", "suburb", "industrial", "us-uniform")


def require_synth() -> None:
    """One-line :class:`HoloError` (not a traceback) when the renderer's optional dependencies are missing."""
    missing = []
    for name in SYNTH_MODULES:
        try:
            importlib.import_module(name)
        except ImportError:
            missing.append(name)
    if missing:
        raise HoloError(f"rendering needs {', '.join(missing)}, not installed: pip install 'holo[synth]'")


def _size(text: str) -> tuple[int, int]:
    m = re.fullmatch(r"\s*(-?\d+)\s*[xX]\s*(-?\d+)\s*", text)
    if not m:
        raise argparse.ArgumentTypeError(f"image size '{text}' is not WIDTHxHEIGHT (e.g. 800x450)")
    w, h = int(m.group(1)), int(m.group(2))
    if w <= 0 or h <= 0:
        raise argparse.ArgumentTypeError(f"image size '{text}' must be positive")
    return w, h


def register(subparsers: argparse._SubParsersAction) -> None:
    p = subparsers.add_parser(
        "synth",
        help="render a synthetic nuScenes (or Argoverse 2) dataset",
        description="Build a 3D world from an OSM extract (or a procedural city), drive through it with the "
        "nuScenes camera rig and write a nuScenes dataroot with holo's SD map, splits and semantic sidecars "
        "(--format av2: the Argoverse 2 ring cameras and the AV2 sensor-dataset layout).",
    )
    src = p.add_mutually_exclusive_group(required=True)
    src.add_argument("--osm", help="OSM extract (.osm, .osm.bz2, .osm.pbf)")
    src.add_argument("--procedural", action="store_true", help="generate a procedural city instead")
    p.add_argument(
        "--preset",
        choices=PRESET_NAMES,
        default="dense",
        help="--procedural: the kind of city (dense: a European centre, the default; us-grid: long "
        "blocks of detached houses; suburb; industrial)",
    )
    p.add_argument("--out", required=True, help="output dataroot (must not exist unless --overwrite)")
    p.add_argument("--scenes", type=count(1), default=4, help="number of scenes (default 4)")
    p.add_argument("--seed", type=int, default=0, help="random seed (default 0)")
    p.add_argument(
        "--image-size",
        type=_size,
        default=None,
        metavar="WxH",
        help="default 800x450 (nuscenes); 512x388 for av2 (its landscape cameras; ring_front_center is HxW)",
    )
    p.add_argument(
        "--duration", type=positive(3600.0), default=20.0, help="scene length in seconds (default 20)"
    )
    p.add_argument("--traffic", type=count(0, 200), default=6, help="moving cars per scene (default 6)")
    p.add_argument("--version", default="v1.0-holo", help="nuScenes version folder (default v1.0-holo)")
    p.add_argument("--conditions", default="day,dusk,night,rain", help="lighting conditions to draw from")
    p.add_argument(
        "--drift-sigma",
        type=non_negative(100.0),
        default=2.0,
        help="SD-map drift std per axis, m (default 2)",
    )
    p.add_argument(
        "--jitter", type=non_negative(100.0), default=0.5, help="SD-map per-node jitter std, m (default 0.5)"
    )
    p.add_argument(
        "--drop-roads", type=fraction, default=0.05, help="fraction of roads missing from the SD map"
    )
    p.add_argument("--drop-buildings", type=fraction, default=0.1, help="fraction of buildings missing")
    p.add_argument(
        "--drop-features",
        type=fraction,
        default=0.1,
        help="fraction of the mapped features (trees, poles, footways...) missing as well (default: 0.1)",
    )
    p.add_argument(
        "--val-fraction",
        type=fraction,
        default=0.25,
        help="fraction of the scenes that are validation drives (default 0.25; at least one of each split "
        "unless 1)",
    )
    p.add_argument(
        "--val-area",
        type=fraction,
        default=0.0,
        help="northern fraction of the world kept for the validation drives (default 0: split by scene)",
    )
    p.add_argument(
        "--area-gap", type=non_negative(), default=300.0, help="m between train and val areas (default 300)"
    )
    p.add_argument("--overwrite", action="store_true", help="replace an existing output directory")
    p.add_argument(
        "--nuscenes-location",
        help="write the dataset as real nuScenes of this map holds it (name, origin, OSM drift, official "
        "scene names of --version v1.0-mini or v1.0-trainval, OSM in DIR/osm, no holo/ sidecars)",
    )
    p.add_argument(
        "--format",
        choices=FORMATS,
        default="nuscenes",
        help="dataset layout: nuscenes (default) or av2 (Argoverse 2 sensor dataset: seven ring cameras, "
        "train/val log folders, OSM in DIR/osm/<CITY>.osm)",
    )
    p.add_argument(
        "--av2-city",
        default="PIT",
        type=str.upper,
        help="--format av2: the AV2 city whose frame holds the world (ATX, DTW, MIA, PAO, PIT, WDC; default PIT)",
    )
    p.add_argument("--no-progress", action="store_true", help="hide the progress bar")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from pathlib import Path

    require_synth()
    from holo.synth.generate import SynthConfig, generate
    from holo.synth.procedural import PRESETS
    from holo.synth.sdmap import ErrorModel
    from holo.synth.sources import from_osm, procedural
    from holo.synth.trajectory import DriveConfig

    out = Path(args.out)
    if out.exists() and not args.overwrite:
        raise InputError(f"output directory {out} already exists (pass --overwrite to replace it)")
    av2 = None
    if args.format == "av2":
        from holo.data.av2 import require_pyarrow
        from holo.synth.av2_writer import AV2Layout

        require_pyarrow()
        if args.nuscenes_location:
            raise InputError(
                "--nuscenes-location writes the nuScenes layout: it does not go with --format av2"
            )
        av2 = AV2Layout(city=args.av2_city)
    cfg = SynthConfig(
        scenes=args.scenes,
        seed=args.seed,
        resolution=args.image_size or DEFAULT_RESOLUTION[args.format],
        version=args.version,
        drive=replace(DriveConfig(), duration_s=args.duration),
        error_model=ErrorModel(
            drift_sigma_m=args.drift_sigma,
            jitter_m=args.jitter,
            drop_roads=args.drop_roads,
            drop_buildings=args.drop_buildings,
            drop_features=args.drop_features,
        ),
        traffic_per_scene=args.traffic,
        conditions=tuple(c.strip() for c in args.conditions.split(",") if c.strip()),
        val_fraction=args.val_fraction,
        val_area=args.val_area,
        area_gap_m=args.area_gap,
        nuscenes_location=args.nuscenes_location,
    )
    if args.scenes < 2:
        log.warning(
            "one scene goes to the training split; the validation split is empty (--scenes 2 or more for both)"
        )
    if args.preset != "dense" and not args.procedural:
        raise InputError("--preset chooses a procedural city: it needs --procedural")
    source = (
        procedural(args.seed, PRESETS[args.preset], name=args.preset)
        if args.procedural
        else from_osm(args.osm, args.seed)
    )
    # SIGTERM unwinds like Ctrl-C (holo.cli.main), so the staging folder of a stopped run is removed.
    generate(
        out,
        source.world,
        source.origin,
        source.location,
        cfg,
        overwrite=args.overwrite,
        world_info=source.info,
        progress=not args.no_progress,
        av2=av2,
    )
    where = f" as Argoverse 2 ({av2.city})" if av2 else ""
    log.info(f"wrote {cfg.scenes} scenes of {source.location} to {out}{where}")
    return 0
