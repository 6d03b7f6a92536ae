"""``holo fit-coarse --checkpoint CKPT``: fit the coarse stage's class models to a model's own BEV.

The exhaustive coarse stage (``model.coarse``) scores poses with P(BEV class | distance to the map's
pixels of that class). Its defaults describe true BEV masks; a camera model's predicted BEV is softer
and differently biased, so the probabilities are refitted, at the true poses of training samples, to
the BEV that the model itself predicts. ``--out`` writes a copy of the checkpoint whose stored config
carries the fitted section with the coarse stage enabled, and the overrides given on the command line
(``sequence.spread_floor_m=[...]``, a dataroot): the checkpoint holds the config it was fitted with.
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
    from holo.inference import build_from_config, load_model, read_checkpoint
    from holo.log import progress_bar
    from holo.models.class_model import class_models_config
    from holo.models.fit_search import fit_class_models
    from holo.models.template import build_template

    if (args.checkpoint is None) == (args.config is None):
        raise InputError(
            "fit-coarse needs either --checkpoint (a model's coarse stage) or --config (a search)"
        )
    bev_grid, map_grid = grids(cfg := _config(args))
    if args.checkpoint is not None:
        model, _ = load_model(args.checkpoint, cfg)
        bev = model.bev_network()
        if bev is None:
            raise InputError(f"{args.checkpoint}: fit-coarse needs a checkpoint with a BEV network")
        matcher = build_template(cfg, bev_grid, map_grid, section="model.coarse")
        if bev.mode == "camera":
            matcher.bev = bev
    else:
        if cfg.model.name != "template":
            raise InputError(f"{args.config}: fit-coarse --config needs model.name=template")
        matcher = build_from_config(cfg).exhaustive_search()
    matcher.set_rings(tuple(args.rings_m))
    ds = build_dataset(cfg, args.split, train=False)
    step = max(1, len(ds.frames) // args.samples)
    ds.frames = ds.frames[::step][: args.samples]
    loader = DataLoader(ds, batch_size=4, shuffle=False, collate_fn=collate, num_workers=args.workers)
    with torch.inference_mode():
        batches = (b for b in progress_bar(loader, desc="fit coarse stage", unit="batch") if "pose_gt" in b)
        fitted = fit_class_models(matcher, batches)
    models = {name: class_models_config(m) for name, m in fitted.items()}
    if args.config is not None:
        section = {"rings_m": list(matcher.rings_m), **models}
        print(OmegaConf.to_yaml({"model": {"template": section}}), end="")
        log.info(f"fitted on {len(ds.frames)} samples of split '{args.split}'")
        if args.out:
            fitted_cfg = OmegaConf.merge(cfg, {"model": {"template": section}})
            out = Path(args.out)
            with atomic_path(out) as tmp:
                tmp.write_text(OmegaConf.to_yaml(fitted_cfg, resolve=True))
            log.info(f"wrote {out} (the config with the fitted class models)")
        return 0
    section = {
        "enabled": True,
        "refine_iterations": args.refine_iterations,
        "yaw_step_deg": cfg.model.coarse.yaw_step_deg,
        "rings_m": list(matcher.rings_m),
        **models,
    }
    print(OmegaConf.to_yaml({"model": {"coarse": section}}), end="")
    log.info(f"fitted on {len(ds.frames)} samples of split '{args.split}'")
    if args.out:
        ckpt, stored = read_checkpoint(args.checkpoint)
        saved = OmegaConf.merge(apply_overrides(stored, args.overrides), {"model": {"coarse": section}})
        ckpt["hyper_parameters"]["cfg"] = OmegaConf.to_container(saved, resolve=True)
        out = Path(args.out)
        with atomic_path(out) as tmp:
            torch.save(ckpt, tmp)
        log.info(f"wrote {out} (coarse stage enabled)")
    return 0


def _config(args: argparse.Namespace):
    from holo.config import apply_overrides, load_config
    from holo.inference import checkpoint_config

    if args.checkpoint is not None:
        return apply_overrides(checkpoint_config(args.checkpoint), args.overrides)
    return load_config(args.config, args.overrides)


def _rings(text: str) -> tuple[float, ...]:
    if text.strip().lower() in ("", "none"):
        return ()
    try:
        return tuple(float(v) for v in text.split(","))
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected metres like 10,20 or 'none', got {text!r}") from None


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "fit-coarse",
        help="fit the class models of a checkpoint's coarse stage (or of a search config) to its BEV",
    )
    p.add_argument("--checkpoint", help="HOLO checkpoint whose BEV the coarse stage is fitted to")
    p.add_argument("--config", help="or: a search config (model.name=template) whose class models are fitted")
    p.add_argument("--split", default="train", help="split the samples come from (default train)")
    p.add_argument("--samples", type=count(1), default=256, help="samples, evenly spread over the split")
    p.add_argument(
        "--out",
        help="write a copy of the checkpoint with the fitted coarse stage enabled (--config: the config, fitted, as YAML)",
    )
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
