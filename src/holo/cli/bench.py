"""``holo bench CONFIG [--iterations 1 2 6] [--json OUT]``: latency per stage, FPS, GFLOPs."""

from __future__ import annotations

import argparse
import json
from pathlib import Path


def _bench(args: argparse.Namespace) -> int:
    import torch

    from holo.bench import format_benchmark, run_benchmark
    from holo.config import load_config
    from holo.inference import resolve_device

    device = str(resolve_device(args.device))
    if args.threads:
        torch.set_num_threads(args.threads)
    cfg = load_config(args.config, args.overrides)
    device_type = torch.device(device).type
    # bf16 autocast: on CPUs with AMX or AVX512-BF16, oneDNN runs the convolutions in bfloat16.
    with torch.autocast(device_type, dtype=torch.bfloat16, enabled=args.bf16):
        result = run_benchmark(
            cfg, sorted(set(args.iterations)), device, args.repeats, args.warmup, flops=not args.no_flops
        )
    result["config"] = str(args.config)
    result["precision"] = "bf16 autocast" if args.bf16 else "fp32"
    print(format_benchmark(result))
    if args.json:
        Path(args.json).parent.mkdir(parents=True, exist_ok=True)
        Path(args.json).write_text(json.dumps(result, indent=2))
    return 0


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("bench", help="latency per stage, FPS and GFLOPs of a config")
    p.add_argument("config", help="experiment YAML whose model is timed")
    p.add_argument("--iterations", type=int, nargs="+", default=[1, 2, 6], help="iteration counts to time")
    p.add_argument("--device", default="auto", help="auto (a GPU where there is one), cpu or cuda[:N]")
    p.add_argument("--repeats", type=int, default=20, help="timed runs per stage (the median is reported)")
    p.add_argument("--warmup", type=int, default=3, help="untimed runs before timing")
    p.add_argument("--threads", type=int, help="torch CPU threads")
    p.add_argument("--no-flops", action="store_true", help="skip FLOP counting")
    p.add_argument("--bf16", action="store_true", help="time under bfloat16 autocast (default: fp32)")
    p.add_argument("--json", help="write the numbers to this file")
    p.add_argument("overrides", nargs="*", help="config overrides key=value")
    p.set_defaults(func=_bench)
