"""Training-sample throughput of one loader worker at the paper's sizes (images 128x352, BEV 64 m at
0.25 m/px, map 128 m at 0.5 m/px) on a synthetic dataset.

    python benchmarks/bench_data.py [--data DATAROOT] [--samples 100]

Without --data, one procedural scene at 800x450 (the synthetic default) is rendered into a temporary
folder first. The map rasters are built before timing (they are built once per location and cached).
"""

from __future__ import annotations

import argparse
import tempfile
import time
from pathlib import Path

from omegaconf import OmegaConf

from holo.bench import machine_description
from holo.config import load_config
from holo.data.datamodule import build_dataset

ROOT = Path(__file__).resolve().parents[1]


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--data", help="a synthetic dataroot (default: render one scene now)")
    parser.add_argument("--samples", type=int, default=100)
    args = parser.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        root = Path(args.data) if args.data else _render(Path(tmp) / "root")
        cfg = load_config(ROOT / "configs" / "holo_nuscenes.yaml")
        OmegaConf.set_struct(cfg, False)
        cfg.data.update(
            {
                "dataset": "nuscenes",
                "dataroot": str(root),
                "version": "v1.0-holo",
                "cache_dir": str(Path(tmp) / "cache"),
            }
        )
        ds = build_dataset(cfg, "all", train=True)
        n = min(args.samples, len(ds))
        ds[0]
        t = time.perf_counter()
        for i in range(n):
            ds[i]
        rate = n / (time.perf_counter() - t)
    print(f"machine: {machine_description()}, one worker (one process)")
    print(
        f"{n} training samples (5 cameras 128x352, map 256x256, BEV 256x256): {rate:.1f} samples/s per worker"
    )


def _render(root: Path) -> Path:
    from holo.synth.generate import SynthConfig, generate
    from holo.synth.sources import procedural

    src = procedural(0)
    return generate(root, src.world, src.origin, src.location, SynthConfig(scenes=1), world_info=src.info)


if __name__ == "__main__":
    main()
