"""Cost of the HOLO network: forward GFLOPs at 1, 2 and 6 iterations and CPU latency of each stage.

FLOPs are counted by ``torch.utils.flop_counter.FlopCounterMode`` on the forward pass at batch 1
(multiply and add counted separately; ``GMACs`` = FLOPs / 2 is the unit that thop/fvcore, and most
papers, call "GFLOPs"). Only the forward pass is counted: torch's backward formula for grouped
(depthwise) convolutions overcounts, and inference cost is what the paper's table compares. Sampling
(grid_sample), pooling, softmax and element-wise ops are not counted by either tool. The CPU
attention kernel gets the formula torch uses for its CUDA attention kernels.

    python benchmarks/bench_model.py [--config configs/holo_nuscenes.yaml] [--threads 2] [--repeats 3]
"""

from __future__ import annotations

import argparse
import statistics
import time
from pathlib import Path

import torch
from omegaconf import OmegaConf
from torch.utils.flop_counter import FlopCounterMode, register_flop_formula, sdpa_flop_count

from holo.bench import machine_description, synthetic_batch
from holo.models import build_model

ROOT = Path(__file__).resolve().parents[1]
#: The paper's marginal cost of one more HOLO iteration (Table "performance comparison").
PAPER_GFLOPS_PER_ITERATION = 0.98


@register_flop_formula(torch.ops.aten._scaled_dot_product_flash_attention_for_cpu)
def _cpu_sdpa_flops(query_shape, key_shape, value_shape, *args, out_shape=None, **kwargs) -> int:
    """torch counts the CUDA attention kernels only; the CPU one does the same two matrix products."""
    return sdpa_flop_count(query_shape, key_shape, value_shape)


def dummy_batch(cfg) -> dict[str, torch.Tensor]:
    """A batch of one with a ring of cameras (``holo.bench.synthetic_batch``): costs do not depend on values."""
    return synthetic_batch(cfg, torch.device("cpu"))


def count_flops(model: torch.nn.Module, batch: dict[str, torch.Tensor]) -> tuple[int, int]:
    """(total forward FLOPs, of which attention products)."""
    counter = FlopCounterMode(display=False)
    with torch.no_grad(), counter:
        model(batch)
    per_op = counter.get_flop_counts()["Global"]
    attention = sum(v for op, v in per_op.items() if "scaled_dot_product" in str(op))
    return counter.get_total_flops(), attention


def median_time(fn, repeats: int) -> float:
    fn()  # warm-up: allocations, lazy init
    times = []
    for _ in range(repeats):
        t = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t)
    return statistics.median(times)


def stage_latency(model, batch, repeats: int) -> dict[str, float]:
    """Median CPU seconds of each stage; ``iteration`` is one lookup + head step."""
    est = model.estimator
    with torch.no_grad():
        phi_bev, _ = model.bev(batch)
        phi_map, _ = model.map_encoder(batch["map"])
        out = {
            "BEV perception": median_time(lambda: model.bev(batch), repeats),
            "map encoder": median_time(lambda: model.map_encoder(batch["map"]), repeats),
        }
        full = median_time(lambda: est(phi_bev, phi_map), repeats)
        n = est.iterations
        est.iterations = 1
        one = median_time(lambda: est(phi_bev, phi_map), repeats)
        est.iterations = n
        if n > 1:
            out["estimator, per extra iteration"] = (full - one) / (n - 1)
        out["estimator, 1 iteration"] = one
        out[f"estimator, all {est.iterations} iterations"] = full
        out["whole model"] = median_time(lambda: model(batch), repeats)
    return out


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--config", default=str(ROOT / "configs" / "holo_nuscenes.yaml"))
    parser.add_argument("--ca-config", default=str(ROOT / "configs" / "holo_ca_nuscenes.yaml"))
    parser.add_argument("--threads", type=int, default=2)
    parser.add_argument("--repeats", type=int, default=3)
    args = parser.parse_args()
    torch.set_num_threads(args.threads)
    print(
        f"machine: {machine_description()}, {torch.get_num_threads()} torch threads, torch {torch.__version__}"
    )

    cfg = OmegaConf.load(args.config)
    batch = dummy_batch(cfg)
    print(f"\n{Path(args.config).name}: forward cost at batch 1")
    gflops = {}
    for n in (1, 2, 6):
        OmegaConf.update(cfg, "model.estimator.iterations", n)
        torch.manual_seed(0)
        model = build_model(cfg).eval()
        gflops[n] = count_flops(model, batch)[0] / 1e9
        print(f"  {n} iteration(s): {gflops[n]:8.2f} GFLOPs = {gflops[n] / 2:8.2f} GMACs")
    per_iter = (gflops[6] - gflops[1]) / 5
    verdict = "under" if per_iter / 2 < PAPER_GFLOPS_PER_ITERATION else "OVER"
    print(
        f"  marginal cost per iteration: {per_iter:.3f} GFLOPs = {per_iter / 2:.3f} GMACs "
        f"({verdict} the paper's +{PAPER_GFLOPS_PER_ITERATION} GFLOPs, in MACs)"
    )
    print(f"  parameters: {sum(p.numel() for p in model.parameters()) / 1e6:.2f} M")
    print(f"\n{Path(args.config).name}: CPU latency, median of {args.repeats}, 6 iterations")
    for stage, sec in stage_latency(model, batch, args.repeats).items():
        print(f"  {stage:34s} {sec * 1e3:9.1f} ms")

    ca = OmegaConf.load(args.ca_config)
    print(f"\n{Path(args.ca_config).name}: forward cost at batch 1 (paper: 109.10 / 118.93 GFLOPs)")
    previous = None
    for n in (1, 2):
        OmegaConf.update(ca, "model.estimator.iterations", n)
        model = build_model(ca).eval()
        total, attn = (f / 1e9 for f in count_flops(model, dummy_batch(ca)))
        print(
            f"  {n} iteration(s): {total:8.2f} GFLOPs = {total / 2:8.2f} GMACs "
            f"(attention products {attn:.2f} GFLOPs; without them {total - attn:.2f} GFLOPs)"
        )
        if previous is not None:
            print(
                f"  marginal cost per iteration: {total - previous[0]:.2f} GFLOPs, {total - attn - previous[1]:.2f} without attention"
            )
        previous = (total, total - attn)


if __name__ == "__main__":
    main()
