"""``holo train CONFIG [key=value ...]``, ``holo eval [CONFIG] [--checkpoint CKPT]`` and ``holo report``."""

from __future__ import annotations

import argparse
import logging
from pathlib import Path

from holo.cli.args import count, positive

log = logging.getLogger(__name__)


def _train(args: argparse.Namespace) -> int:
    from holo.config import load_config
    from holo.train.trainer import train

    cfg = load_config(args.config, args.overrides)
    run_dir = Path(args.run_dir or Path("runs") / Path(args.config).stem)
    last = train(cfg, run_dir, resume=args.resume)
    log.info(f"checkpoints: {last.parent}  logs: {run_dir}")
    return 0


def _eval(args: argparse.Namespace) -> int:
    from holo.config import apply_overrides, load_config
    from holo.errors import InputError
    from holo.inference import checkpoint_config
    from holo.train.evaluate import evaluate, report_text, write_json

    overrides = list(args.overrides)
    config = args.config
    if config is not None and "=" in config and not Path(config).is_file():
        overrides.insert(0, config)  # `holo eval --checkpoint CKPT key=value`: no CONFIG given
        config = None
    if args.noise_m is not None:
        overrides.append(f"data.noise_m={args.noise_m}")
    if args.bev_mpp is not None:
        overrides.append(f"grid.bev.mpp={args.bev_mpp}")
    if args.sequence is not None:
        overrides.append(f"sequence.frames={args.sequence}")
    if args.future is not None:
        overrides.append(f"sequence.future={args.future}")
    if config is None:
        if args.checkpoint is None:
            raise InputError("holo eval needs a CONFIG, a --checkpoint, or both")
        cfg = apply_overrides(checkpoint_config(args.checkpoint), overrides)
        name = Path(args.checkpoint).stem
    else:
        cfg = load_config(config, overrides)
        name = Path(config).stem
    report = evaluate(
        cfg, args.checkpoint, split=args.split, num_workers=args.workers, device=args.device, limit=args.limit
    )
    print(report_text(report, name=f"{name}: {report['model']}"))
    if args.json:
        write_json(report, args.json)
        log.info(f"wrote {args.json}")
    return 0


def _report(args: argparse.Namespace) -> int:
    from holo.errors import InputError
    from holo.train.report import FIGURES, benchmark_report

    runs = {}
    for item in args.runs:
        label, sep, run = item.rpartition("=")
        if not sep or not label or not run:
            raise InputError(f"run '{item}' must be LABEL=RUN_DIR")
        runs[label] = run
    md = benchmark_report(runs, args.out, args.curves, [tuple(c) for c in args.compare or []])
    print(md.read_text(), end="")
    figures = [md.parent / f for f in FIGURES if (md.parent / f).is_file()]
    log.info(f"wrote {', '.join(map(str, [md, *figures]))}")
    return 0


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("train", help="train a model from a config")
    p.add_argument("config", help="experiment YAML (configs/)")
    p.add_argument("--run-dir", help="where checkpoints and logs go (default runs/<config name>)")
    p.add_argument("--resume", action="store_true", help="continue from RUN_DIR/checkpoints/last.ckpt")
    p.add_argument("overrides", nargs="*", help="config overrides key=value")
    p.set_defaults(func=_train)

    e = sub.add_parser("eval", help="evaluate a checkpoint with the paper's tables")
    e.add_argument(
        "config", nargs="?", help="config YAML (default: the config stored in --checkpoint, with overrides)"
    )
    e.add_argument("--checkpoint", help="trained weights (not needed for model.name=template)")
    e.add_argument("--split", default="val", help="split to evaluate (all: every scene)")
    e.add_argument("--json", help="write the numbers to this JSON file")
    e.add_argument("--noise-m", type=positive(1000.0), help="prior translation noise (robustness table: 40)")
    e.add_argument("--bev-mpp", type=positive(), help="BEV resolution (cross-resolution table: 0.5)")
    e.add_argument(
        "--sequence",
        type=count(0),
        metavar="K",
        help="fuse each keyframe's search with its drive's K previous keyframes by odometry (sequence.*)",
    )
    e.add_argument(
        "--future",
        type=count(0),
        metavar="F",
        help="offline smoothing: also fuse the drive's F next keyframes (sequence.future)",
    )
    e.add_argument("--workers", type=count(0), default=0, help="data loader worker processes")
    e.add_argument("--device", default="auto", help="auto (a GPU where there is one), cpu or cuda[:N]")
    e.add_argument("--limit", type=count(1), help="evaluate only the first N samples")
    e.add_argument("overrides", nargs="*", help="config overrides key=value")
    e.set_defaults(func=_eval)

    r = sub.add_parser("report", help="table and convergence figure of several evaluated runs")
    r.add_argument("runs", nargs="+", metavar="LABEL=RUN_DIR", help="run directory with eval.json and logs")
    r.add_argument("--out", required=True, help="folder for results.md and convergence.png")
    r.add_argument("--curves", nargs="+", metavar="LABEL", help="runs drawn in the figure (default all)")
    r.add_argument(
        "--compare",
        nargs=2,
        action="append",
        metavar=("A", "B"),
        help="table the paired differences of runs A and B (repeatable)",
    )
    r.set_defaults(func=_report)
