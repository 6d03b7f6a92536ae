"""What the paper's training recipe costs, measured without a GPU: FLOPs and activation memory of one
training step (``holo.bench.training_cost``), turned into memory per GPU at the recipe's batch and the
recipe's total FLOPs, with the time this takes at a few sustained throughputs.

    python benchmarks/train_cost.py [--config configs/holo_nuscenes.yaml] [--out FILE] [overrides ...]

FLOPs and saved tensors do not depend on the device; the memory is a lower bound of a GPU's peak
(allocator slack, the CUDA context and backward's transient buffers come on top). ``gpu_check.py``
measures the real peak where a GPU is at hand.
"""

from __future__ import annotations

import argparse
from pathlib import Path

from holo.bench import estimate, training_cost
from holo.config import load_config
from holo.train.evaluate import write_json

ROOT = Path(__file__).resolve().parents[1]


def main(argv: list[str] | None = None) -> dict:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--config", default=str(ROOT / "configs/holo_nuscenes.yaml"))
    p.add_argument(
        "--tflops",
        type=float,
        nargs="+",
        default=[25.0, 50.0, 100.0],
        help="sustained TFLOP/s to convert the recipe's FLOPs into hours",
    )
    p.add_argument("--out", help="write the numbers to this JSON file")
    p.add_argument("overrides", nargs="*", help="config overrides key=value")
    args = p.parse_args(argv)
    cfg = load_config(args.config, args.overrides)
    bs, steps = int(cfg.train.batch_size), int(cfg.train.steps)
    result: dict = {"config": str(args.config), "overrides": args.overrides, "batch_size": bs, "steps": steps}
    for name, bf16 in (("fp32", False), ("bf16", True)):
        cost = training_cost(cfg, bf16=bf16)
        est = estimate(cost, bs, steps)
        est["hours_at_tflops"] = {str(t): est["recipe_pflops"] * 1e3 / t / 3600 for t in args.tflops}
        result[name] = {"cost": cost, "estimate": est}
        hours = ", ".join(f"{h:.1f} h at {t} TFLOP/s" for t, h in est["hours_at_tflops"].items())
        print(
            f"{name}: {cost['params'] / 1e6:.2f} M parameters; per sample {cost['flops_per_sample'] / 1e9:.1f} "
            f"GFLOPs and {cost['activation_bytes_per_sample'] / 2**20:.0f} MiB of activations; batch {bs}: "
            f">= {est['memory_gib']:.1f} GiB, {est['tflops_per_step']:.2f} TFLOPs a step; {steps} steps: "
            f"{est['recipe_pflops']:.0f} PFLOPs ({hours})",
            flush=True,
        )
    if args.out:
        write_json(result, args.out)
    return result


if __name__ == "__main__":
    main()
