"""Evaluation of a checkpoint with the paper's tables (final iteration, every iteration, IoU)."""

from __future__ import annotations

import json
import math
from pathlib import Path

import torch
from omegaconf import DictConfig, OmegaConf
from torch.utils.data import DataLoader
from tqdm import tqdm

from holo.data.datamodule import build_dataset
from holo.data.dataset import collate
from holo.data.odometry import simulated_odometry
from holo.errors import InputError
from holo.files import atomic_path
from holo.inference import load_model, resolve_device, world_poses
from holo.inference.sequence import SequenceFusion, calibration, search_volume
from holo.metrics import format_table
from holo.train.module import EvalAccumulator, HoloModule


def load_checkpoint(
    path: str | Path, cfg: DictConfig | None = None, map_location: str = "cpu"
) -> tuple[HoloModule, DictConfig]:
    """``holo.inference.load_model`` wrapped in the training module (its loss and metrics)."""
    model, saved = load_model(path, cfg, map_location)
    return HoloModule(saved, model=model).eval(), saved


#: Models without learned weights: ``evaluate`` builds them from the config when no checkpoint is given.
WEIGHTLESS_MODELS = ("template",)


def build_module(cfg: DictConfig, checkpoint: str | Path | None) -> HoloModule:
    """The module to evaluate: a checkpoint's, or for a weightless model (no checkpoint) the config's."""
    if checkpoint is not None:
        return load_checkpoint(checkpoint, cfg)[0]
    name = cfg.model.name
    if name not in WEIGHTLESS_MODELS:
        raise InputError(f"model.name={name!r} has learned weights: evaluating it needs --checkpoint")
    return HoloModule(cfg).eval()


class Sequence:
    """Sequential localization in ``evaluate``: the model's search volumes of each drive's keyframes
    fused over ``sequence.frames`` past keyframes (``holo.inference.sequence``)."""

    def __init__(self, cfg: DictConfig, model: torch.nn.Module, frames: list) -> None:
        seq = cfg.sequence
        temperature, floor = calibration(model, seq.temperature, seq.floor)
        self.fusion = SequenceFusion(search_volume(model), int(seq.frames), temperature, floor)
        self.scene = {f.token: f.scene for f in frames}
        self.odometry = simulated_odometry(
            frames,
            float(seq.odometry_noise_pct),
            float(seq.odometry_noise_deg),
            int(cfg.seed),
            float(seq.odometry_scale_pct),
            float(seq.odometry_drift_deg_per_100m),
        )

    def fuse(self, out: dict, batch: dict, acc: EvalAccumulator) -> dict:
        """The output with its estimate replaced by the fused one; the keyframe's own goes to ``acc``'s
        single-frame metrics."""
        acc.single_frame.update(world_poses(batch["pose_prior"], out["pose_tile"][-1]), batch["pose_gt"])
        poses, margins = [], []
        for i, token in enumerate(batch["token"]):
            odo = torch.tensor(self.odometry[token], dtype=torch.float64)
            pose, _, margin = self.fusion.step(
                self.scene[token], out["pose_volume"][i], batch["pose_prior"][i], odo
            )
            poses.append(pose)
            margins.append(margin)
        return {
            **out,
            **self.fusion.outputs(torch.stack(poses).to(out["pose_tile"][-1]), torch.stack(margins)),
        }


def evaluate(
    cfg: DictConfig,
    checkpoint: str | Path | None,
    split: str = "val",
    batch_size: int | None = None,
    num_workers: int = 0,
    device: str = "cpu",
    limit: int | None = None,
) -> dict:
    """Run a checkpoint (or a weightless model, ``checkpoint=None``) over a split with fixed priors; returns
    the report (see ``EvalAccumulator.report``)."""
    if limit is not None and limit < 1:
        raise InputError(f"--limit must be >= 1, got {limit}")
    dev = resolve_device(device)
    module = build_module(cfg, checkpoint).to(dev)
    ds = build_dataset(cfg, split, train=False)
    if limit:
        ds.frames = ds.frames[:limit]
    loader = DataLoader(
        ds,
        batch_size=batch_size or int(cfg.train.batch_size),
        shuffle=False,
        num_workers=num_workers,
        collate_fn=collate,
    )
    acc = EvalAccumulator(float(cfg.grid.bev.mpp))
    sequence = Sequence(cfg, module.model, ds.frames) if int(cfg.sequence.frames) > 0 else None
    tokens: list[str] = []
    skipped: list[str] = []
    with torch.inference_mode():
        for batch in tqdm(loader, desc=f"eval {split}", unit="batch"):
            skipped += batch.get("skipped", [])
            if "pose_gt" not in batch:
                continue
            batch = {k: v.to(device) if isinstance(v, torch.Tensor) else v for k, v in batch.items()}
            out = module(batch)
            if sequence is not None:
                out = sequence.fuse(out, batch, acc)
            acc.update(out, batch)
            if "confidence" in out:  # a model's own confidence replaces the one read off its iterates
                acc.confidence[-1] = out["confidence"].detach().double().cpu().numpy()
            tokens += list(batch["token"])
    report = acc.report()
    if acc.per_iteration:
        # Per-sample final errors with their scene, for paired and scene-bootstrap comparisons of runs.
        scene_of = {f.token: f.scene for f in ds.frames}
        final = acc.per_iteration[-1]
        report["samples"] = {
            "token": tokens,
            "scene": [scene_of[t] for t in tokens],
            "position_m": final.values("position_m").tolist(),
            "orientation_deg": final.values("orientation_deg").tolist(),
        }
    if sequence is not None:
        report["single_frame"] = acc.single_frame.compute()
        report["sequence"] = {
            **OmegaConf.to_container(cfg.sequence),
            "temperature": sequence.fusion.temperature,
            "floor": sequence.fusion.floor,
        }
    report["split"], report["checkpoint"] = split, None if checkpoint is None else str(checkpoint)
    report["skipped"] = len(skipped)
    return report


def _same_metrics(a: dict, b: dict, tol: float = 1e-3) -> bool:
    """Whether two metric dicts agree to ``tol`` in every number of ``a`` (recalls nested one level):
    the search's estimate and the same estimate read back through the pose state differ by rounding."""

    def close(x, y) -> bool:
        if isinstance(x, dict):
            return isinstance(y, dict) and all(close(v, y.get(k)) for k, v in x.items())
        return isinstance(y, int | float) and (x == y or abs(x - y) <= tol)

    return all(close(v, b.get(k)) for k, v in a.items())


def report_text(report: dict, name: str = "HOLO") -> str:
    """The paper's tables as text: final iteration, per iteration, lateral/longitudinal, IoU."""
    seq = report.get("sequence")
    rows = {name if seq is None else f"{name}, sequence of {seq['frames']} past keyframes": report}
    if "single_frame" in report:
        rows["each keyframe alone"] = report["single_frame"]
    if "coarse" in report and not _same_metrics(report["coarse"], report.get("single_frame", report)):
        rows["coarse stage alone"] = report["coarse"]  # not when the search's estimate is the final one
    if "prior" in report:
        rows["prior (no localization)"] = report["prior"]
    lines = [format_table(rows, title=f"Localization ({report.get('split', '')}, final iteration)")]
    per = {f"iteration {i + 1}": r for i, r in enumerate(report["per_iteration"])}
    lines += ["", format_table(per, title="Per iteration")]
    lines += [
        "",
        f"lateral error {report['lateral_m']:.2f} m, longitudinal error {report['longitudinal_m']:.2f} m, "
        f"median position {report['median_position_m']:.2f} m, median yaw {report['median_orientation_deg']:.2f}°",
    ]
    rho = report.get("confidence_vs_error")
    if rho is not None and math.isfinite(rho):
        lines.append(
            f"confidence vs position error: Spearman {rho:.2f} (negative: lower confidence goes with larger error)"
        )
    else:  # a single iteration without a search has no update to measure convergence by
        lines.append(
            "confidence vs position error: undefined (one iteration and no search, or under 3 samples)"
        )
    iou = report["iou"]
    lines += [
        f"IoU: BEV road {iou['bev_road']:.2f}, BEV building {iou['bev_building']:.2f}, "
        f"map road {iou['map_road']:.2f}, map building {iou['map_building']:.2f}"
    ]
    if "bev_iou_by_range_m" in report:
        bands = ", ".join(
            f"{band} m {v['road']:.1f} / {v['building']:.1f}"
            for band, v in report["bev_iou_by_range_m"].items()
        )
        lines.append(f"BEV IoU by range, road / building: {bands}")
    return "\n".join(lines)


def _finite_or_null(x):
    """NaN/inf (e.g. IoU of a class absent everywhere) -> null, so the file is strict JSON."""
    if isinstance(x, dict):
        return {k: _finite_or_null(v) for k, v in x.items()}
    if isinstance(x, list):
        return [_finite_or_null(v) for v in x]
    if isinstance(x, float) and not math.isfinite(x):
        return None
    return x


def write_json(report: dict, path: str | Path) -> None:
    """Write the report atomically."""
    with atomic_path(path) as tmp:
        tmp.write_text(json.dumps(_finite_or_null(report), indent=2, allow_nan=False))
