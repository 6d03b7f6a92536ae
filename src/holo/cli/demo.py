"""``holo demo``: holo's main job on an embedded default, on a fresh machine.

Builds a small synthetic dataset from the bundled real OSM extract of central Helsinki (or reuses the
one cached by an earlier run), loads the checkpoint that ships with holo, localizes every sample with
priors ±30 m / ±30° off, prints the paper's table and writes qualitative figures.
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

from omegaconf import OmegaConf

from holo.errors import InputError

ROOT = Path(__file__).resolve().parents[3]
SHIPPED_CHECKPOINT = ROOT / "checkpoints" / "holo_synth_helsinki.ckpt"
BUNDLED_OSM = ROOT / "tests" / "data" / "helsinki.osm.pbf"
#: The demo's drives: another seed than the benchmark data's (seed 7), so they are unseen scenes.
DEMO_SEED = 1000
#: Every demo drive stays in the benchmark's validation area (the north 35 % of the extract, 300 m from
#: the training drives: configs/bench/reproduce.sh), so the shipped model localizes streets it never saw.
DEMO_AREA = {"val_area": 0.35, "area_gap_m": 300.0}


def demo_dataset(root: Path, scenes: int, image_size: tuple[int, int], duration_s: float) -> Path:
    """The demo dataroot, generated once (same seed and settings -> same dataset) and then reused."""
    from holo.synth.generate import SynthConfig, generate
    from holo.synth.sources import from_osm
    from holo.synth.trajectory import DriveConfig

    stamp = {
        "seed": DEMO_SEED,
        "scenes": scenes,
        "image_size": list(image_size),
        "duration_s": duration_s,
        "osm": BUNDLED_OSM.name,
        **DEMO_AREA,
    }
    marker = root / "holo" / "demo.json"
    if marker.is_file() and json.loads(marker.read_text()) == stamp:
        print(f"[1/4] dataset: reusing {root}")
        return root
    print(
        f"[1/4] dataset: rendering {scenes} scenes of synthetic Helsinki (held-out area) into {root} (once)"
    )
    src = from_osm(BUNDLED_OSM, DEMO_SEED)
    cfg = SynthConfig(
        scenes=scenes,
        seed=DEMO_SEED,
        image_size=image_size,
        drive=DriveConfig(duration_s=duration_s),
        val_fraction=1.0,
        **DEMO_AREA,
    )
    generate(root, src.world, src.origin, src.location, cfg, overwrite=True, world_info=src.info)
    marker.write_text(json.dumps(stamp))
    return root


def run(args: argparse.Namespace) -> int:
    from holo.train.evaluate import evaluate, load_checkpoint, report_text, write_json

    t0 = time.perf_counter()
    ckpt = Path(args.checkpoint)
    if not ckpt.is_file():
        raise InputError(f"checkpoint {ckpt} not found (the shipped one is {SHIPPED_CHECKPOINT})")
    out = Path(args.out)
    root = demo_dataset(Path(args.data), args.scenes, (352, 198), args.duration)
    print(f"[2/4] model: {ckpt}")
    _, cfg = load_checkpoint(ckpt)
    OmegaConf.update(cfg, "data.dataroot", str(root))
    OmegaConf.update(cfg, "data.cache_dir", None)
    print(
        f"[3/4] localizing the samples of {root} (priors ±{cfg.data.noise_m:g} m, ±{cfg.data.noise_deg:g}°)"
    )
    report = evaluate(cfg, ckpt, split="all", limit=args.limit)
    print(report_text(report, name="HOLO (shipped)"))
    write_json(report, out / "metrics.json")
    print(f"[4/4] figures -> {out}")
    from holo.cli.main import main as holo_main

    n = report["n"]
    for i in range(min(args.figures, n)):
        index = str(i * max(1, n // max(args.figures, 1)))
        holo_main(
            [
                "localize",
                "--checkpoint",
                str(ckpt),
                "--data",
                str(root),
                "--split",
                "all",
                "--sample",
                index,
                "--out",
                str(out / f"localization_{int(index):03d}.png"),
            ]
        )
    print(
        f"done in {time.perf_counter() - t0:.0f} s: {out / 'metrics.json'} and {args.figures} figures in {out}"
    )
    return 0


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("demo", help="localize synthetic Helsinki with the shipped model")
    p.add_argument("--checkpoint", default=str(SHIPPED_CHECKPOINT))
    p.add_argument(
        "--data", default=str(ROOT / "data" / "demo-helsinki"), help="where the demo dataset is cached"
    )
    p.add_argument("--scenes", type=int, default=3, help="drives to render and localize (default 3)")
    p.add_argument("--duration", type=float, default=20.0, help="seconds of driving per scene")
    p.add_argument("--limit", type=int, help="localize only the first N samples")
    p.add_argument("--figures", type=int, default=3)
    p.add_argument("--out", default=str(ROOT / "outputs" / "demo"))
    p.set_defaults(func=run)
