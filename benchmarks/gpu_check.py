"""The GPU numbers of docs/model.md in one short run: inference latency of a config at 1 / 2 / 6 iterations
(fp32 and bf16 autocast), training steps per second in bf16 at the config's batch size, peak memory.

    python benchmarks/gpu_check.py [--config configs/holo_nuscenes.yaml] [--device cuda] [--out FILE]

Everything runs on synthetic batches (``holo.bench.synthetic_batch``): costs do not depend on the values.
``--quick`` shrinks repeats and steps so that the script itself is tested on a CPU (tests/test_bench.py).
The training step is the paper's: AdamW, the full loss, gradients clipped at norm 1.0.
"""

from __future__ import annotations

import argparse
import json
import time
from contextlib import nullcontext
from pathlib import Path

import torch
from omegaconf import OmegaConf

from holo.bench import format_benchmark, run_benchmark, synthetic_batch
from holo.config import load_config
from holo.models import build_loss, build_model
from holo.train.evaluate import write_json

ROOT = Path(__file__).resolve().parents[1]


def train_speed(cfg, device: torch.device, batch_size: int, steps: int, warmup: int, bf16: bool) -> dict:
    """Steps per second and peak memory of the paper's training step (forward, loss, backward, AdamW)."""
    torch.manual_seed(0)
    model = build_model(cfg).to(device).train()
    loss_fn = build_loss(cfg).to(device)
    opt = torch.optim.AdamW(model.parameters(), lr=cfg.train.lr)
    batch = synthetic_batch(cfg, device, batch_size)
    amp = torch.autocast(device.type, dtype=torch.bfloat16) if bf16 else nullcontext()

    def step() -> float:
        opt.zero_grad(set_to_none=True)
        with amp:
            total, _ = loss_fn(model(batch), batch)
        total.backward()
        torch.nn.utils.clip_grad_norm_(model.parameters(), 1.0)
        opt.step()
        return float(total.detach())

    for _ in range(warmup):
        step()
    if device.type == "cuda":
        torch.cuda.synchronize(device)
        torch.cuda.reset_peak_memory_stats(device)
    t = time.perf_counter()
    losses = [step() for _ in range(steps)]
    if device.type == "cuda":
        torch.cuda.synchronize(device)
    dt = time.perf_counter() - t
    out = {
        "batch_size": batch_size,
        "bf16": bf16,
        "steps": steps,
        "steps_per_s": steps / dt,
        "samples_per_s": steps * batch_size / dt,
        "loss_finite": all(v == v and abs(v) != float("inf") for v in losses),
    }
    if device.type == "cuda":
        out["peak_memory_gib"] = torch.cuda.max_memory_allocated(device) / 2**30
    return out


def main(argv: list[str] | None = None) -> dict:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--config", default=str(ROOT / "configs/holo_nuscenes.yaml"))
    p.add_argument("--device", default="cuda")
    p.add_argument("--batch-size", type=int, help="training batch (default: the config's train.batch_size)")
    p.add_argument("--quick", action="store_true", help="few repeats and steps (a CPU smoke run)")
    p.add_argument("--out", help="write the numbers to this JSON file")
    p.add_argument("overrides", nargs="*", help="config overrides key=value")
    args = p.parse_args(argv)
    cfg = load_config(args.config, args.overrides)
    dev = torch.device(args.device)
    repeats, warmup, steps = (2, 1, 2) if args.quick else (30, 5, 20)
    result: dict = {"config": str(args.config), "overrides": args.overrides, "torch": torch.__version__}
    for name, bf16 in (("inference_fp32", False), ("inference_bf16", True)):
        amp = torch.autocast(dev.type, dtype=torch.bfloat16) if bf16 else nullcontext()
        with amp:
            result[name] = run_benchmark(
                cfg, [1, 2, 6], args.device, repeats, warmup, flops=(name.endswith("32"))
            )
        print(f"== {name}\n{format_benchmark(result[name])}", flush=True)
    bs = args.batch_size or int(OmegaConf.select(cfg, "train.batch_size", default=4))
    result["train_bf16"] = train_speed(cfg, dev, bs, steps, warmup, bf16=True)
    print(f"== training (bf16 autocast): {json.dumps(result['train_bf16'])}", flush=True)
    if args.out:
        write_json(result, args.out)
    return result


if __name__ == "__main__":
    main()
