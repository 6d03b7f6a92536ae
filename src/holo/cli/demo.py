"""``holo demo``: holo's main job on an embedded default, on a fresh machine.

Builds a small synthetic dataset from the bundled real OSM extract of central Helsinki (or reuses the
one cached by an earlier run), loads the checkpoint that ships with holo, localizes every sample with
priors ±30 m / ±30° off, prints the paper's table (each keyframe alone, and fused with its drive's previous
keyframes: ``--sequence``) and writes qualitative figures.

Both files come from the installed package (:mod:`holo.assets`); the dataset and the outputs go to
``./holo-demo/`` of the directory the command runs in (``--data``, ``--out``), never into the package.
"""

from __future__ import annotations

import argparse
import hashlib
import json
import logging
import time
from pathlib import Path

from omegaconf import OmegaConf

from holo.cli.args import count, positive
from holo.errors import InputError

log = logging.getLogger(__name__)

#: Defaults of --data and --out, relative to the current working directory.
DEFAULT_DATA = Path("holo-demo") / "data"
DEFAULT_OUT = Path("holo-demo") / "outputs"
#: The demo's drives: another seed than the benchmark data's (seed 7), so they are unseen scenes.
DEMO_SEED = 1000
#: Every demo drive stays in the benchmark's validation area (the north 35 % of the extract, 300 m from
#: the training drives: configs/bench/reproduce.sh), so the shipped model localizes streets it never saw.
DEMO_AREA = {"val_area": 0.35, "area_gap_m": 300.0}


def file_identity(path: Path) -> dict:
    """Name, size and SHA-256 of a file: what the dataset stamp records of the OSM extract."""
    digest = hashlib.sha256()
    with path.open("rb") as f:
        for block in iter(lambda: f.read(1 << 20), b""):
            digest.update(block)
    return {"name": path.name, "bytes": path.stat().st_size, "sha256": digest.hexdigest()}


def demo_dataset(
    root: Path, scenes: int, resolution: tuple[int, int], duration_s: float, osm: Path | None = None
) -> Path:
    """The demo dataroot, generated once (same seed, settings and OSM file -> same dataset), then reused.

    ``osm`` defaults to the bundled Helsinki extract. An existing ``root`` is replaced only when it is
    empty or an earlier demo dataset (it has ``holo/demo.json``), never a directory of something else.
    """
    from holo.assets import helsinki_osm

    osm = helsinki_osm() if osm is None else Path(osm)
    if not osm.is_file():
        raise InputError(f"OSM file {osm} not found")
    stamp = {
        "seed": DEMO_SEED,
        "scenes": scenes,
        "resolution": list(resolution),
        "duration_s": duration_s,
        "osm": file_identity(osm),
        **DEMO_AREA,
    }
    marker = root / "holo" / "demo.json"
    if marker.is_file() and json.loads(marker.read_text()) == stamp:
        log.info(f"[1/4] dataset: reusing {root}")
        return root
    if root.exists() and not marker.is_file() and (not root.is_dir() or any(root.iterdir())):
        raise InputError(
            f"--data {root} exists and is not a holo demo dataset (no holo/demo.json): remove it or pass another"
        )
    from holo.cli.synth import require_synth

    require_synth()
    from holo.synth.generate import SynthConfig, generate
    from holo.synth.sources import from_osm
    from holo.synth.trajectory import DriveConfig

    log.info(
        f"[1/4] dataset: rendering {scenes} synthetic scenes of {osm.name} (held-out area) into {root} (once)"
    )
    src = from_osm(osm, DEMO_SEED)
    cfg = SynthConfig(
        scenes=scenes,
        seed=DEMO_SEED,
        resolution=resolution,
        drive=DriveConfig(duration_s=duration_s),
        val_fraction=1.0,
        **DEMO_AREA,
    )
    generate(root, src.world, src.origin, src.location, cfg, overwrite=True, world_info=src.info)
    marker.write_text(json.dumps(stamp))
    return root


def run(args: argparse.Namespace) -> int:
    from holo.assets import shipped_checkpoint
    from holo.inference import load_model
    from holo.train.evaluate import evaluate, report_text, write_json

    t0 = time.perf_counter()
    ckpt = shipped_checkpoint() if args.checkpoint is None else Path(args.checkpoint)
    if not ckpt.is_file():
        raise InputError(f"checkpoint {ckpt} not found")
    out = Path(args.out)
    root = demo_dataset(Path(args.data), args.scenes, (352, 198), args.duration, args.osm)
    log.info(f"[2/4] model: {ckpt}")
    model, cfg = load_model(ckpt)  # read once: the evaluation and the figures share it
    OmegaConf.update(cfg, "data.dataroot", str(root))
    OmegaConf.update(cfg, "data.cache_dir", None)
    OmegaConf.update(cfg, "sequence.frames", args.sequence)
    log.info(
        f"[3/4] localizing the samples of {root} (priors ±{cfg.data.noise_m:g} m, ±{cfg.data.noise_deg:g}°)"
    )
    report = evaluate(cfg, ckpt, split="all", limit=args.limit, model=model)
    print(report_text(report, name=f"shipped model ({report['model']})"))
    write_json(report, out / "metrics.json")
    log.info(f"[4/4] figures -> {out}")
    from holo.cli.localize import localize_sample
    from holo.data.datamodule import build_dataset

    ds = build_dataset(cfg, "all", train=False)
    n = report["n"]
    for i in range(min(args.figures, n)):
        index = i * max(1, n // max(args.figures, 1))
        localize_sample(model, cfg, ds, index, str(out / f"localization_{index:03d}.png"))
    log.info(
        f"done in {time.perf_counter() - t0:.0f} s: {out / 'metrics.json'} and {args.figures} figures in {out}"
    )
    return 0


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("demo", help="localize synthetic Helsinki with the shipped model")
    p.add_argument("--checkpoint", help="model to localize with (default: the one shipped with holo)")
    p.add_argument(
        "--osm",
        metavar="FILE",
        help="OSM extract (.osm.pbf/.osm) to render the drives from (default: the bundled central Helsinki)",
    )
    p.add_argument(
        "--data",
        default=str(DEFAULT_DATA),
        help=f"where the demo dataset is cached (default ./{DEFAULT_DATA.as_posix()})",
    )
    p.add_argument(
        "--scenes", type=count(1, 1000), default=3, help="drives to render and localize (default 3)"
    )
    p.add_argument("--duration", type=positive(3600.0), default=20.0, help="seconds of driving per scene")
    p.add_argument("--limit", type=count(1), help="localize only the first N samples")
    p.add_argument(
        "--sequence",
        type=count(0),
        default=8,
        metavar="K",
        help="also fuse each keyframe with its drive's K previous keyframes (default 8; 0: keyframes alone)",
    )
    p.add_argument("--figures", type=count(0), default=3, help="localization figures to write")
    p.add_argument(
        "--out",
        default=str(DEFAULT_OUT),
        help=f"metrics.json and figures (default ./{DEFAULT_OUT.as_posix()})",
    )
    p.set_defaults(func=run)
