"""The camera model's largest misses, one per drive: its BEV beside the true one, class by class.

    python benchmarks/far_range.py --checkpoint CKPT --eval EVAL.json [--n 3] [--ring-m 27]
        [--out docs/benchmark/far_range.png] [key=value ...]

The config is the checkpoint's, with the overrides (``data.dataroot=DIR``). ``EVAL.json`` is
``holo eval --checkpoint CKPT ... --json`` on the same validation split; its
per-keyframe errors pick the rows (the ``--n`` largest position errors, at most one per drive). The
ring marks ``--ring-m`` metres, by default where the model's depth bins end (``model.lift.depth``).
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import torch

from holo.config import apply_overrides, grids, map_classes
from holo.data.datamodule import build_dataset
from holo.data.dataset import collate
from holo.errors import InputError
from holo.inference import checkpoint_config, load_model
from holo.viz.bev import bev_comparison_figure


def largest_misses(samples: dict[str, list], n: int) -> list[tuple[str, float]]:
    """(token, position error m) of the ``n`` largest errors, at most one per drive (scene)."""
    order = sorted(range(len(samples["token"])), key=lambda i: -samples["position_m"][i])
    picked, scenes = [], set()
    for i in order:
        if samples["scene"][i] not in scenes:
            scenes.add(samples["scene"][i])
            picked.append((samples["token"][i], float(samples["position_m"][i])))
        if len(picked) == n:
            break
    return picked


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--checkpoint", required=True)
    p.add_argument("--eval", required=True, help="holo eval --json of the checkpoint")
    p.add_argument("--n", type=int, default=3)
    p.add_argument("--ring-m", type=float, help="default: the end of the model's depth bins")
    p.add_argument("--out", default="far_range.png")
    p.add_argument("overrides", nargs="*")
    args = p.parse_args()

    cfg = apply_overrides(checkpoint_config(args.checkpoint), args.overrides)
    model, cfg = load_model(args.checkpoint, cfg)
    samples = json.loads(Path(args.eval).read_text())["samples"]
    picked = largest_misses(samples, args.n)
    ds = build_dataset(cfg, "val", train=False)
    index = {f.token: i for i, f in enumerate(ds.frames)}
    missing = [t for t, _ in picked if t not in index]
    if missing:
        raise InputError(
            f"{args.eval}: keyframe {missing[0]} is not in {cfg.data.dataroot}'s validation split"
        )
    bev_grid, _ = grids(cfg)
    rows = []
    with torch.inference_mode():
        for token, err in picked:
            batch = collate([ds[index[token]]])
            _, logits = model.bev_network()(batch)
            prob = torch.sigmoid(logits[0]).numpy()
            rows.append((f"{token[:8]}: {err:.1f} m off", prob, batch["bev_target"][0].float().numpy()))
    ring = args.ring_m if args.ring_m is not None else float(cfg.model.lift.depth[1])
    path = bev_comparison_figure(
        rows, bev_grid, list(map_classes(cfg)), args.out, ring_m=ring,
        ring_label=f"{ring:g} m, where the depth bins end" if args.ring_m is None else "",
        title=f"{bev_grid.height_m:g} m BEV in the ego frame: the camera model's {len(rows)} largest misses, "
        "one per drive",
    )  # fmt: skip
    print(path)


if __name__ == "__main__":
    main()
