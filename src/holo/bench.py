"""Latency per stage, FPS and GFLOPs of a HOLO config on the current device (``holo bench``).

Timings are medians over many repeats after warm-up, synchronising CUDA around each; FLOPs come from
``torch.utils.flop_counter`` on the forward pass at batch 1 (multiply and add counted separately, so
GMACs = GFLOPs / 2 — the unit most papers call "GFLOPs"). The marginal cost of one more iteration is
the difference between the largest and smallest iteration counts asked for, per iteration.
"""

from __future__ import annotations

import copy
import os
import platform
import statistics
import time
from collections.abc import Callable, Iterable
from pathlib import Path

import numpy as np
import torch
from omegaconf import DictConfig, OmegaConf
from torch.utils.flop_counter import FlopCounterMode

from holo.config import grids
from holo.data.batch import camera_inputs
from holo.geometry import SE2, homography_to_corners, relative_pose_to_homography
from holo.inference.checkpoint import build_from_config
from holo.models.kinds import LocalizationModel


def synthetic_batch(cfg: DictConfig, device: torch.device, batch_size: int = 1) -> dict[str, torch.Tensor]:
    """A batch (``holo.data.batch``, training targets included) of rigs of cameras looking outwards,
    built by the same preprocessing as real images: costs do not depend on the values."""
    with torch.autocast("cpu", enabled=False):  # built on the CPU in float32 whatever the caller's autocast
        return {k: v.to(device) for k, v in _synthetic_batch(cfg, batch_size).items()}


def _synthetic_batch(cfg: DictConfig, batch_size: int) -> dict[str, torch.Tensor]:
    bev, map_grid = grids(cfg)
    h, w = (int(v) for v in cfg.data.image_size)
    n = cfg.data.n_cameras
    yaw = torch.arange(n) * (2 * torch.pi / n)
    c, s, z, o = yaw.cos(), yaw.sin(), torch.zeros(n), torch.ones(n)
    rz = torch.stack(
        [torch.stack([c, -s, z], -1), torch.stack([s, c, z], -1), torch.stack([z, z, o], -1)], -2
    )
    cam_to_ego = torch.tensor([[0.0, 0, 1], [-1, 0, 0], [0, -1, 0]])  # optical axis forward, x right
    k = torch.tensor([[0.5 * w, 0, w / 2], [0, 0.5 * w, h / 2], [0, 0, 1]])
    rng = np.random.default_rng(0)
    images = [rng.integers(0, 256, (h, w, 3), dtype=np.uint8) for _ in range(n)]
    cams = camera_inputs(
        images, k.expand(n, 3, 3).numpy(), (rz @ cam_to_ego).numpy(), np.tile([1.0, 0.0, 1.5], (n, 1)), (h, w)
    )
    g = torch.Generator().manual_seed(0)
    rel = SE2(torch.tensor([[3.0, -2.0, 0.1]], dtype=torch.float64).expand(batch_size, 3))
    h_gt = relative_pose_to_homography(rel, bev, map_grid)
    c = int(cfg.model.n_classes)
    raster = (torch.rand(batch_size, c, map_grid.height, map_grid.width, generator=g) > 0.8).float()
    batch = {
        **{key: v[None].expand(batch_size, *v.shape).contiguous() for key, v in cams.items()},
        "map": raster,
        "map_target": raster.clone(),
        "bev_target": (torch.rand(batch_size, c, bev.height, bev.width, generator=g) > 0.8).float(),
        "pose_gt_tile": rel.data.float(),
        "H_gt": h_gt.float(),
        "corners_gt": homography_to_corners(h_gt, bev.corners_px(torch.float64)).float(),
    }
    return batch


def median_seconds(fn: Callable[[], object], device: torch.device, repeats: int, warmup: int) -> float:
    def timed() -> float:
        if device.type == "cuda":
            torch.cuda.synchronize(device)
        t = time.perf_counter()
        fn()
        if device.type == "cuda":
            torch.cuda.synchronize(device)
        return time.perf_counter() - t

    for _ in range(warmup):
        timed()
    return statistics.median(timed() for _ in range(repeats))


def gflops(model: torch.nn.Module, batch: dict) -> float:
    counter = FlopCounterMode(display=False)
    with torch.inference_mode(), counter:
        model(batch)
    return counter.get_total_flops() / 1e9


def saved_tensor_bytes(fn: Callable[[], torch.Tensor], exclude: Iterable[torch.Tensor] = ()) -> int:
    """Bytes of the distinct storages autograd saves for backward while ``fn`` builds its graph (the
    activation memory a training step holds at its peak, whatever the device), less ``exclude``'s (the
    parameters, which the model holds anyway). Runs ``fn`` once and returns before any backward."""
    skip = {t.untyped_storage().data_ptr() for t in exclude}
    seen: dict[int, int] = {}

    def pack(t: torch.Tensor) -> torch.Tensor:
        st = t.untyped_storage()
        if st.data_ptr() not in skip:
            seen[st.data_ptr()] = st.nbytes()
        return t

    with torch.autograd.graph.saved_tensors_hooks(pack, lambda t: t):
        out = fn()
    del out
    return sum(seen.values())


def training_cost(cfg: DictConfig, batch_sizes: tuple[int, int] = (1, 2), bf16: bool = False) -> dict:
    """Device-independent cost of one training step of ``cfg`` (full loss, forward and backward): its
    FLOPs and saved activations, measured at two batch sizes and split into a part per sample and a
    fixed part, and the bytes of weights, gradients and AdamW's two moments (float32 master weights).

    Returns ``params``, ``state_bytes``, ``flops_per_sample`` / ``flops_fixed`` and
    ``activation_bytes_per_sample`` / ``activation_bytes_fixed``; ``estimate`` turns them into a batch's
    memory and a recipe's FLOPs. Autocast in bfloat16 (``bf16``) is measured on the CPU; its autocast casts
    matmuls and convolutions to 16 bits as CUDA's does."""
    from holo.models import build_loss

    torch.manual_seed(0)
    model = build_from_config(cfg).train()
    loss_fn = build_loss(cfg)
    params = [p for p in model.parameters() if p.requires_grad]
    amp = torch.autocast("cpu", dtype=torch.bfloat16, enabled=bf16)
    flops, acts = [], []
    for bs in batch_sizes:
        batch = synthetic_batch(cfg, torch.device("cpu"), bs)

        def loss(batch: dict = batch) -> torch.Tensor:
            with amp:
                return loss_fn(model(batch), batch)[0]

        acts.append(saved_tensor_bytes(loss, params))
        counter = FlopCounterMode(display=False)
        with counter:
            loss().backward()
        model.zero_grad(set_to_none=True)
        flops.append(counter.get_total_flops())
    (b0, b1), n_params = batch_sizes, sum(p.numel() for p in params)
    per = lambda v: (v[1] - v[0]) / (b1 - b0)  # noqa: E731
    return {
        "bf16": bf16,
        "params": n_params,
        "state_bytes": 4 * 4 * n_params,  # weights, gradients, AdamW's exp_avg and exp_avg_sq
        "flops_per_sample": per(flops),
        "flops_fixed": flops[0] - b0 * per(flops),
        "activation_bytes_per_sample": per(acts),
        "activation_bytes_fixed": acts[0] - b0 * per(acts),
    }


def estimate(cost: dict, batch_size: int, steps: int) -> dict:
    """A batch's training memory (GiB; a lower bound of the peak: allocator slack, the framework's context
    and backward's transient buffers come on top) and a recipe's total FLOPs, from ``training_cost``."""
    act = cost["activation_bytes_fixed"] + batch_size * cost["activation_bytes_per_sample"]
    flops = cost["flops_fixed"] + batch_size * cost["flops_per_sample"]
    return {
        "batch_size": batch_size,
        "memory_gib": (cost["state_bytes"] + act) / 2**30,
        "activation_gib": act / 2**30,
        "tflops_per_step": flops / 1e12,
        "recipe_pflops": steps * flops / 1e15,
    }


def stage_latency(
    model: LocalizationModel, batch: dict, device: torch.device, repeats: int, warmup: int
) -> dict[str, float]:
    """Median milliseconds of each stage of one forward pass (the model's ``latency_stages``), and of
    the whole model."""
    with torch.inference_mode():
        stages = model.latency_stages(batch)
        return {name: 1e3 * median_seconds(fn, device, repeats, warmup) for name, fn in stages.items()}


def run_benchmark(
    cfg: DictConfig,
    iterations: list[int],
    device: str = "cpu",
    repeats: int = 20,
    warmup: int = 3,
    flops: bool = True,
) -> dict:
    """Latency per stage and FPS for each iteration count, GFLOPs, and the marginal cost per iteration."""
    dev = torch.device(device)
    batch = synthetic_batch(cfg, dev)
    result: dict = {
        "device": _device_name(dev),
        "torch": torch.__version__,
        "threads": torch.get_num_threads(),
        "config_model": cfg.model.name,
        "repeats": repeats,
        "runs": {},
    }
    for n in iterations:
        c = copy.deepcopy(cfg)
        OmegaConf.update(c, "model.estimator.iterations", n)
        torch.manual_seed(0)
        model = build_from_config(c).to(dev).eval()
        stages = stage_latency(model, batch, dev, repeats, warmup)
        run = {"stages_ms": stages, "fps": 1e3 / stages["whole model"]}
        if flops:
            run["gflops"] = gflops(model, batch)
        result["runs"][str(n)] = run
    lo, hi = str(min(iterations)), str(max(iterations))
    if hi != lo:
        span = max(iterations) - min(iterations)
        r_lo, r_hi = result["runs"][lo], result["runs"][hi]
        result["per_iteration"] = {
            "ms": (r_hi["stages_ms"]["whole model"] - r_lo["stages_ms"]["whole model"]) / span,
            "fps_change_pct": 100.0 * ((r_hi["fps"] / r_lo["fps"]) ** (1 / span) - 1),
        }
        if flops:
            result["per_iteration"]["gflops"] = (r_hi["gflops"] - r_lo["gflops"]) / span
    return result


def machine_description() -> str:
    """CPU model, usable cores and current load: latency on a shared machine is only indicative."""
    cpu = platform.processor() or platform.machine()
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                cpu = line.split(":", 1)[1].strip()
                break
    except OSError:
        pass
    load = f", load average {os.getloadavg()[0]:.1f}" if hasattr(os, "getloadavg") else ""
    return f"{cpu}, {len(os.sched_getaffinity(0))} usable cores{load}"


def _device_name(dev: torch.device) -> str:
    if dev.type == "cuda":
        return torch.cuda.get_device_name(dev)
    return machine_description()


def format_benchmark(result: dict) -> str:
    lines = [
        f"device: {result['device']} (torch {result['torch']}, {result['threads']} threads"
        f"{', ' + result['precision'] if 'precision' in result else ''}), median of {result['repeats']} runs"
    ]
    for n, run in result["runs"].items():
        g = f", {run['gflops']:.2f} GFLOPs ({run['gflops'] / 2:.2f} GMACs)" if "gflops" in run else ""
        lines.append(f"\n{n} iteration(s): {run['fps']:.2f} FPS{g}")
        lines += [f"  {stage:34s} {ms:9.2f} ms" for stage, ms in run["stages_ms"].items()]
    if "per_iteration" in result:
        p = result["per_iteration"]
        g = f", +{p['gflops']:.3f} GFLOPs" if "gflops" in p else ""
        lines.append(f"\none more iteration: {p['ms']:+.2f} ms{g}, {p['fps_change_pct']:+.2f} % FPS")
    return "\n".join(lines)
