"""``holo fit-coarse --checkpoint CKPT``: fit the coarse stage's class models to a model's own BEV.

The exhaustive coarse stage (``model.coarse``) scores poses with P(BEV class | distance to the map's
pixels of that class). Its defaults describe true BEV masks; a camera model's predicted BEV is softer
and differently biased, so the probabilities are refitted, at the true poses of training samples, to
the BEV that the model itself predicts. ``--out`` writes a copy of the checkpoint whose stored config
carries the fitted section with the coarse stage enabled.
"""

from __future__ import annotations

import argparse
import logging
from pathlib import Path

from holo.cli.args import count

log = logging.getLogger(__name__)


def _fit(args: argparse.Namespace) -> int:
    import torch
    from omegaconf import OmegaConf
    from torch.utils.data import DataLoader

    from holo.config import apply_overrides, grids
    from holo.data.datamodule import build_dataset
    from holo.data.dataset import collate
    from holo.errors import InputError
    from holo.files import atomic_path
    from holo.inference import checkpoint_config, load_model, read_checkpoint
    from holo.log import progress_bar
    from holo.models.class_model import class_models_config
    from holo.models.fit_search import fit_class_models
    from holo.models.template import build_template

    cfg = apply_overrides(checkpoint_config(args.checkpoint), args.overrides)
    model, _ = load_model(args.checkpoint, cfg)
    bev = model.bev_network()
    if bev is None:
        raise InputError(f"{args.checkpoint}: fit-coarse needs a checkpoint with a BEV network")
    bev_grid, map_grid = grids(cfg)
    matcher = build_template(cfg, bev_grid, map_grid, section="model.coarse")
    matcher.set_rings(tuple(args.rings_m))
    if bev.mode == "camera":
        matcher.bev = bev
    ds = build_dataset(cfg, args.split, train=False)
    step = max(1, len(ds.frames) // args.samples)
    ds.frames = ds.frames[::step][: args.samples]
    loader = DataLoader(ds, batch_size=4, shuffle=False, collate_fn=collate, num_workers=args.workers)
    with torch.inference_mode():
        batches = (b for b in progress_bar(loader, desc="fit coarse stage", unit="batch") if "pose_gt" in b)
        road, building = fit_class_models(matcher, batches)
    section = {
        "enabled": True,
        "refine_iterations": args.refine_iterations,
        "yaw_step_deg": cfg.model.coarse.yaw_step_deg,
        "rings_m": list(matcher.rings_m),
        "road": class_models_config(road),
        "building": class_models_config(building),
    }
    print(OmegaConf.to_yaml({"model": {"coarse": section}}), end="")
    log.info(f"fitted on {len(ds.frames)} samples of split '{args.split}'")
    if args.out:
        ckpt, stored = read_checkpoint(args.checkpoint)
        saved = OmegaConf.merge(stored, {"model": {"coarse": section}})
        ckpt["hyper_parameters"]["cfg"] = OmegaConf.to_container(saved, resolve=True)
        out = Path(args.out)
        with atomic_path(out) as tmp:
            torch.save(ckpt, tmp)
        log.info(f"wrote {out} (coarse stage enabled)")
    return 0


def _rings(text: str) -> tuple[float, ...]:
    if text.strip().lower() in ("", "none"):
        return ()
    try:
        return tuple(float(v) for v in text.split(","))
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected metres like 10,20 or 'none', got {text!r}") from None


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("fit-coarse", help="fit the coarse stage's class models to a checkpoint's own BEV")
    p.add_argument("--checkpoint", required=True, help="HOLO checkpoint whose BEV the stage is fitted to")
    p.add_argument("--split", default="train", help="split the samples come from (default train)")
    p.add_argument("--samples", type=count(1), default=256, help="samples, evenly spread over the split")
    p.add_argument("--out", help="write a copy of the checkpoint with the fitted coarse stage enabled")
    p.add_argument(
        "--refine-iterations",
        type=count(0),
        help="HOLO iterations after the search in the written checkpoint (default: all; 0: none)",
    )
    p.add_argument(
        "--rings-m",
        type=_rings,
        default=(10.0, 20.0),
        help="range rings from the ego (metres, comma-separated; 'none': one ring), each with its own class models",
    )
    p.add_argument("--workers", type=count(0), default=0, help="data loader worker processes")
    p.add_argument("overrides", nargs="*", help="config overrides key=value")
    p.set_defaults(func=_fit)
