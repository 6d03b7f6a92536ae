"""``holo localize --checkpoint CKPT --data DATAROOT --sample TOKEN|INDEX [--out fig.png]``."""

from __future__ import annotations

import argparse
import logging
import math
from typing import Any

from holo.errors import InputError

log = logging.getLogger(__name__)


def _localize(args: argparse.Namespace) -> int:
    from omegaconf import OmegaConf

    from holo.assets import shipped_checkpoint
    from holo.data.datamodule import build_dataset
    from holo.inference import load_model

    model, cfg = load_model(args.checkpoint or shipped_checkpoint())
    OmegaConf.update(cfg, "data.dataroot", args.data)
    OmegaConf.update(cfg, "data.cache_dir", None)
    if args.version:
        OmegaConf.update(cfg, "data.version", args.version)
    ds = build_dataset(cfg, args.split, train=False)
    tokens = [f.token for f in ds.frames]
    if args.sample in tokens:
        index = tokens.index(args.sample)
    elif args.sample.isdigit() and int(args.sample) < len(ds):
        index = int(args.sample)
    else:
        raise InputError(
            f"--sample {args.sample!r} is neither a sample token nor an index below {len(ds)} of split '{args.split}'"
        )
    localize_sample(model, cfg, ds, index, args.out)
    return 0


def localize_sample(model: Any, cfg: Any, ds: Any, index: int, out_png: str | None = None) -> None:
    """Localize sample ``index`` of dataset ``ds`` with a loaded ``model`` (config ``cfg``), print the
    estimate, its errors, confidence and spread, and draw the figure to ``out_png``."""
    import torch

    from holo.config import grids
    from holo.data.dataset import collate
    from holo.inference.predictor import Predictor
    from holo.metrics import pose_errors
    from holo.viz.localization import localization_figure

    sample = ds[index]
    batch = collate([sample])
    predictor = Predictor(model, cfg)
    out = predictor.outputs(batch)
    pred = predictor.prediction(out, batch["pose_prior"])
    est = torch.from_numpy(pred.pose[0])
    gt, prior = batch["pose_gt"][0], batch["pose_prior"][0]
    fmt = lambda p: f"x {p[0]:.2f} m, y {p[1]:.2f} m, yaw {math.degrees(p[2]):.2f}°"  # noqa: E731
    print(f"sample {index} ({ds.frames[index].token}, {ds.frames[index].location}): {model.describe()}")
    print(f"  prior     {fmt(prior.tolist())}")
    print(f"  estimate  {fmt(est.tolist())}")
    print(f"  truth     {fmt(gt.tolist())}")
    for name, p in (("prior", prior), ("estimate", est)):
        e = pose_errors(p[None], gt[None])
        print(
            f"  {name} error: {e.position_m[0]:.2f} m (lateral {e.lateral_m[0]:.2f}, longitudinal "
            f"{e.longitudinal_m[0]:.2f}), {e.orientation_deg[0]:.2f}°"
        )
    line = f"  confidence {pred.confidence[0]:.2f}"
    if pred.position_std_m is not None:
        along, across = pred.position_std_m[0]
        line += f", spread along / across the heading {along:.2f} / {across:.2f} m (1 std)"
    print(line)
    if out_png:
        bev, map_grid = grids(cfg)
        e = pose_errors(est[None], gt[None])
        frame = ds.frames[index]
        title = (
            f"{frame.location}, sample {index} ({model.describe()}): error {e.position_m[0]:.2f} m, "
            f"{e.orientation_deg[0]:.2f}°, confidence {pred.confidence[0]:.2f}"
        )
        names = [c.name for c in ds.frames[index].cameras]
        iterations = any(s.startswith("HOLO iteration") for s in model.stage_names())
        path = localization_figure(sample, out, bev, map_grid, names, out_png, title, iterations)
        log.info(f"figure: {path}")


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("localize", help="localize one sample of a dataset and draw it")
    p.add_argument("--checkpoint", help="trained checkpoint (default: the one shipped with holo)")
    p.add_argument("--data", required=True, help="a nuScenes(-format) dataroot")
    p.add_argument("--version", help="table version (default: the checkpoint's)")
    p.add_argument("--sample", required=True, help="sample token or index in the split")
    p.add_argument("--split", default="val", help="split the sample comes from")
    p.add_argument("--out", help="write the qualitative figure here (.png)")
    p.set_defaults(func=_localize)
