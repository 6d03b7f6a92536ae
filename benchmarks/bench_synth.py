"""Speed of the synthetic-data generator: world building, one 6-camera render, and a full sample on disk.

Run: .venv/bin/python benchmarks/bench_synth.py [--size 800x450] [--samples 10] [--osm FILE (default: the bundled Helsinki extract)]
"""

from __future__ import annotations

import argparse
import tempfile
import time
from dataclasses import replace
from pathlib import Path

import numpy as np

from holo.assets import helsinki_osm
from holo.bench import machine_description
from holo.synth.generate import SynthConfig, generate
from holo.synth.lighting import CONDITIONS, sample_lighting
from holo.synth.render import Renderer, ground_raster
from holo.synth.rig import nuscenes_rig
from holo.synth.sources import from_osm, procedural
from holo.synth.trajectory import DriveConfig, drive


def bench_world(name: str, make) -> object:
    t = time.perf_counter()
    src = make()
    w = src.world
    print(
        f"[{name}] world: {time.perf_counter() - t:.2f} s  ({len(w.roads)} roads, {len(w.buildings)} buildings, "
        f"{len(w.walls.faces)} wall triangles, {len(w.parked_cars)} parked cars)"
    )
    return src


def bench_render(name: str, src, size: tuple[int, int], samples: int) -> None:
    cams = nuscenes_rig(*size)
    rng = np.random.default_rng(0)
    tr = drive(src.world, rng, DriveConfig(duration_s=20.0))
    others = np.array(
        [drive(src.world, rng, DriveConfig(duration_s=20.0), near=tr.xy[0]).poses for _ in range(6)]
    )
    t = time.perf_counter()
    r = Renderer(src.world, cams, src.world.parked_cars, 0)
    x0, y0 = tr.xy.min(0) - 150
    x1, y1 = tr.xy.max(0) + 150
    g = ground_raster(src.world, (x0, y0, x1, y1))
    print(f"[{name}] renderer + ground raster setup: {time.perf_counter() - t:.2f} s")
    for cond in CONDITIONS:
        light = sample_lighting(rng, cond)
        r.render(tr.poses[0], others[:, 0], np.arange(6), light, g, rng)  # warm-up
        times = []
        for k in range(samples):
            i = k % len(tr.t)
            t = time.perf_counter()
            r.render(tr.poses[i], others[:, i], np.arange(6), light, g, rng)
            times.append(time.perf_counter() - t)
        print(
            f"[{name}] render 6 x {size[0]}x{size[1]} ({cond:5s}, 6 moving cars): median {np.median(times):.3f} s, "
            f"min {np.min(times):.3f} s per sample ({6 * size[0] * size[1] / np.median(times) / 1e6:.2f} M px/s)"
        )


def bench_generate(name: str, src, size: tuple[int, int]) -> None:
    cfg = replace(SynthConfig(scenes=1, resolution=size), drive=DriveConfig(duration_s=5.0))
    with tempfile.TemporaryDirectory() as d:
        t = time.perf_counter()
        generate(Path(d) / "ds", src.world, src.origin, src.location, cfg, progress=False)
        dt = time.perf_counter() - t
    print(
        f"[{name}] generate 1 scene x 11 samples incl. JPEG/PNG, tables, maps, SD map: {dt:.2f} s "
        f"({dt / 11:.3f} s per sample)"
    )


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--size", default="800x450")
    ap.add_argument("--samples", type=int, default=10)
    ap.add_argument("--osm", default=str(helsinki_osm()))
    a = ap.parse_args()
    size = tuple(int(v) for v in a.size.lower().split("x"))
    print(f"machine: {machine_description()}")
    worlds = [("procedural", lambda: procedural(0))]
    if Path(a.osm).is_file():
        worlds.append((Path(a.osm).name, lambda: from_osm(a.osm, 0)))
    for name, make in worlds:
        src = bench_world(name, make)
        bench_render(name, src, size, a.samples)
        bench_generate(name, src, size)


if __name__ == "__main__":
    main()
