"""``holo data show CONFIG --index I --out fig.png``: look at one sample before training on a dataset."""

from __future__ import annotations

import argparse
import logging

from holo.errors import InputError

log = logging.getLogger(__name__)


def show(args: argparse.Namespace) -> int:
    from holo.config import grids, load_config
    from holo.data.datamodule import build_dataset

    cfg = load_config(args.config, args.overrides)
    ds = build_dataset(cfg, args.split, train=args.train)
    if not 0 <= args.index < len(ds):
        raise InputError(f"--index {args.index} out of range: split '{args.split}' has {len(ds)} samples")
    sample = ds[args.index]
    from holo.viz.data import sample_figure

    bev, map_grid = grids(cfg)
    frame = ds.frames[args.index]
    names = (
        [c.name for c in frame.cameras]
        if not args.train
        else [f"camera {i}" for i in range(len(frame.cameras))]
    )
    path = sample_figure(sample, bev, map_grid, names, args.out)
    rel = sample["pose_gt_tile"].tolist()
    print(f"sample {args.index} of '{args.split}' ({frame.token}, scene {frame.scene}, {frame.location})")
    print(
        f"  ground truth in the tile frame: forward {rel[0]:.2f} m, left {rel[1]:.2f} m, yaw {rel[2]:.4f} rad"
    )
    log.info(f"figure: {path}")
    return 0


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("data", help="inspect datasets")
    dsub = p.add_subparsers(dest="data_command", metavar="ACTION", required=True)
    s = dsub.add_parser("show", help="draw one sample: cameras, map tile with GT/prior, targets")
    s.add_argument("config", help="experiment YAML")
    s.add_argument("--index", type=int, default=0, help="sample index in the split")
    s.add_argument("--split", default="val", help="split to draw from")
    s.add_argument("--train", action="store_true", help="apply training augmentation and noise")
    s.add_argument("--out", default="sample.png", help="output PNG")
    s.add_argument("overrides", nargs="*", help="config overrides key=value")
    s.set_defaults(func=show)
