"""Evaluation of a checkpoint with the paper's tables (final iteration, every iteration, IoU)."""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import torch
from omegaconf import DictConfig, OmegaConf
from torch.utils.data import DataLoader

from holo.config import map_classes
from holo.data.datamodule import build_dataset
from holo.data.dataset import collate
from holo.data.odometry import simulated_odometry
from holo.errors import InputError
from holo.files import atomic_path
from holo.inference import load_model, resolve_device, world_poses
from holo.inference.predictor import Predictor
from holo.log import progress_bar
from holo.metrics import ALONG_HEADING_SHIFT_M, DRIVE_BANDS, drive_summary, format_table, stratified
from holo.metrics.evaluation import EvalAccumulator
from holo.train.module import HoloModule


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


#: What ``EvalAccumulator.update`` and the report read of a batch.
_BATCH_KEYS = ("token", "pose_prior", "pose_gt", "bev_target", "map_target")


def _take(d: dict, i: int, keys, b: int) -> dict:
    """Sample ``i`` of a batch or output dict of ``b`` samples as a batch of one: its tensors, lists of
    tensors (per iteration) and lists (tokens) over the batch; other entries (scalars) are left out."""
    per_sample = lambda v: isinstance(v, torch.Tensor) and v.dim() > 0 and len(v) == b  # noqa: E731
    out = {}
    for k in keys:
        v = d[k]
        if per_sample(v):
            out[k] = v[i : i + 1]
        elif isinstance(v, list) and v and all(per_sample(t) for t in v):
            out[k] = [t[i : i + 1] for t in v]
        elif isinstance(v, list) and len(v) == b and not any(isinstance(t, torch.Tensor) for t in v):
            out[k] = [v[i]]
    return out


def _cat(parts: list[dict]) -> dict:
    """``_take``'s samples back into one batch."""
    out = {}
    for k, v in parts[0].items():
        if isinstance(v, torch.Tensor):
            out[k] = torch.cat([p[k] for p in parts])
        elif v and isinstance(v[0], torch.Tensor):
            out[k] = [torch.cat([p[k][j] for p in parts]) for j in range(len(v))]
        else:
            out[k] = [x for p in parts for x in p[k]]
    return out


class Sequence:
    """Sequential localization in ``evaluate``: the model's search volumes of each drive's keyframes
    fused over ``sequence.frames`` past and ``sequence.future`` next keyframes
    (``holo.inference.sequence``). With future keyframes a keyframe's estimate waits for them, so
    ``push`` and ``flush`` return the samples that are complete, in the dataset's order."""

    def __init__(self, cfg: DictConfig, predictor: Predictor, frames: list) -> None:
        seq = cfg.sequence
        self.fusion = predictor.fusion(int(seq.frames), int(seq.future))
        self.scene = {f.token: f.scene for f in frames}
        self.odometry = simulated_odometry(
            frames,
            float(seq.odometry_noise_pct),
            float(seq.odometry_noise_deg),
            int(cfg.seed),
            float(seq.odometry_scale_pct),
            float(seq.odometry_drift_deg_per_100m),
        )
        self._waiting: dict[str, tuple[dict, dict]] = {}

    def push(self, out: dict, batch: dict, acc: EvalAccumulator) -> tuple[dict, dict] | None:
        """A batch's outputs; the keyframe's own estimates go to ``acc``'s single-frame metrics. Returns
        (outputs, batch) of the samples now complete, their estimates replaced by the fused ones."""
        acc.single_frame.update(world_poses(batch["pose_prior"], out["pose_tile"][-1]), batch["pose_gt"])
        keys, b = [k for k in out if k != "pose_volume"], len(batch["token"])
        ready = []
        for i, token in enumerate(batch["token"]):
            self._waiting[token] = (_take(out, i, keys, b), _take(batch, i, _BATCH_KEYS, b))
            odo = torch.tensor(self.odometry[token], dtype=torch.float64)
            ready += self.fusion.push(
                token, self.scene[token], out["pose_volume"][i], batch["pose_prior"][i], odo
            )
        return self._complete(ready)

    def flush(self) -> tuple[dict, dict] | None:
        """The last drive's keyframes still waiting for future ones."""
        return self._complete(self.fusion.flush())

    def _complete(self, ready: list) -> tuple[dict, dict] | None:
        if not ready:
            return None
        tokens, pose, margin, spread = self.fusion.estimates(ready)
        outs, batches = zip(*(self._waiting.pop(token) for token in tokens), strict=True)
        out = _cat(list(outs))
        fused = self.fusion.outputs(pose.to(out["pose_tile"][-1]), margin, spread)
        return {**out, **fused}, _cat(list(batches))


def evaluate(
    cfg: DictConfig,
    checkpoint: str | Path | None,
    split: str = "val",
    batch_size: int | None = None,
    num_workers: int = 0,
    device: str = "cpu",
    limit: int | None = None,
    model: torch.nn.Module | None = None,
) -> dict:
    """Run a checkpoint (or a weightless model, ``checkpoint=None``) over a split with fixed priors; returns
    the report (see ``EvalAccumulator.report``). ``model``: the checkpoint's model already loaded (with
    ``cfg`` its config), so it is not read again."""
    if limit is not None and limit < 1:
        raise InputError(f"--limit must be >= 1, got {limit}")
    dev = resolve_device(device)
    module = (build_module(cfg, checkpoint) if model is None else HoloModule(cfg, model=model).eval()).to(dev)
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
    acc = EvalAccumulator(float(cfg.grid.bev.mpp), map_classes(cfg))
    fuse = int(cfg.sequence.frames) > 0 or int(cfg.sequence.future) > 0
    predictor = Predictor(module.model, cfg)
    sequence = Sequence(cfg, predictor, ds.frames) if fuse else None
    tokens: list[str] = []
    skipped: list[str] = []

    def update(done: tuple[dict, dict] | None) -> None:
        if done is None:
            return
        out, batch = done
        acc.update(out, batch)
        # The predictor's confidence (the model's own where it has one) replaces the accumulator's.
        acc.confidence[-1] = out["confidence"].detach().double().cpu().numpy()
        tokens.extend(batch["token"])

    with torch.inference_mode():
        for batch in progress_bar(loader, desc=f"eval {split}", unit="batch"):
            skipped += batch.get("skipped", [])
            if "pose_gt" not in batch:
                continue
            batch = {k: v.to(dev) if isinstance(v, torch.Tensor) else v for k, v in batch.items()}
            out = predictor.outputs(batch)
            if sequence is None:
                update((out, batch))
            else:
                update(sequence.push(out, batch, acc))
        if sequence is not None:
            update(sequence.flush())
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
            "forward_m": final.values("forward_m").tolist(),
            "left_m": final.values("left_m").tolist(),
            "confidence": np.concatenate(acc.confidence).tolist(),
        }
        if acc.change_pct:
            report["samples"]["along_heading_change_pct"] = np.concatenate(acc.change_pct).tolist()
        if acc.position_std:
            report["samples"]["position_std_m"] = np.concatenate(acc.position_std).tolist()
    if sequence is not None and acc.per_iteration:
        # How much of its drive the fusion could read at each keyframe, and when each drive settles.
        before: dict[str, int] = {}
        seen: dict[str, int] = {}
        for f in ds.frames:
            before[f.token] = seen.get(f.scene, 0)
            seen[f.scene] = before[f.token] + 1
        index = np.array([before[t] for t in tokens])
        report["samples"]["keyframes_before"] = index.tolist()
        report["by_keyframes_before"] = stratified(acc.per_iteration[-1], index, DRIVE_BANDS)
        report["drives"] = drive_summary(report["samples"]["scene"], index, report["samples"]["position_m"])
    if sequence is not None:
        report["single_frame"] = acc.single_frame.compute()
        report["sequence"] = {
            **OmegaConf.to_container(cfg.sequence),
            "temperature": sequence.fusion.temperature,
            "floor": sequence.fusion.floor,
        }
    if "uncertainty" in report:
        # The floor to configure for 95 % within 2 std: today's and the extra one, in quadrature.
        for axis, now in zip(("along", "across"), predictor.spread_floor_m, strict=True):
            u = report["uncertainty"][axis]
            u["spread_floor_m"] = now
            u["floor_for_95_pct_m"] = math.hypot(now, u.pop("extra_floor_for_95_pct_m"))
    report["model"], report["stages"] = module.model.describe(), module.model.stage_names()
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


def report_text(report: dict, name: str | None = None) -> str:
    """The paper's tables as text: final estimate, per stage, lateral/longitudinal, IoU. ``name``
    defaults to the model's description (its stages)."""
    seq = report.get("sequence")
    name = name or report.get("model", "HOLO")
    if seq is None:
        title = name
    else:
        title = f"{name}, sequence of {seq['frames']} past"
        title += f" and {seq['future']} next keyframes" if seq.get("future") else " keyframes"
    rows = {title: report}
    if "single_frame" in report:
        rows["each keyframe alone"] = report["single_frame"]
    searched_first = "coarse" in report and not _same_metrics(
        report["coarse"], report.get("single_frame", report)
    )  # not when the search's estimate is the final one
    if searched_first:
        rows["exhaustive search alone"] = report["coarse"]
    if "prior" in report:
        rows["prior (no localization)"] = report["prior"]
    lines = [format_table(rows, title=f"Localization ({report.get('split', '')}, final estimate)")]
    stages = report.get("stages") or [f"iteration {i + 1}" for i in range(len(report["per_iteration"]))]
    per = dict(zip(stages, report["per_iteration"], strict=True))
    if searched_first:
        per = {"exhaustive search": report["coarse"], **per}
    if len(per) > 1:  # a table of stages only where more than one ran
        lines += ["", format_table(per, title="Per stage")]
    lines += [
        "",
        f"lateral error {report['lateral_m']:.2f} m, longitudinal error {report['longitudinal_m']:.2f} m, "
        f"median position {report['median_position_m']:.2f} m, median yaw {report['median_orientation_deg']:.2f}°",
        f"mean signed error (bias): {report['bias_forward_m']:+.2f} m forward, {report['bias_left_m']:+.2f} m left "
        "of the true pose",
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
    classes = [k[4:] for k in iou if k.startswith("bev_")]
    lines.append(
        "IoU: "
        + ", ".join(f"BEV {c} {iou[f'bev_{c}']:.2f}" for c in classes)
        + ", "
        + ", ".join(f"map {c} {iou[f'map_{c}']:.2f}" for c in classes)
    )
    if "bev_iou_by_range_m" in report:
        bands = ", ".join(
            f"{band} m {v['road']:.1f} / {v['building']:.1f}"
            for band, v in report["bev_iou_by_range_m"].items()
        )
        lines.append(f"BEV IoU by range, road / building: {bands}")
    if "uncertainty" in report:
        u = report["uncertainty"]
        lines.append(
            "posterior spread (along / across the heading): median std "
            f"{u['along']['median_std_m']:.2f} / {u['across']['median_std_m']:.2f} m, errors within 2 std "
            f"{u['along']['within_2_std_pct']:.1f} / {u['across']['within_2_std_pct']:.1f} %, Spearman with "
            f"the error {u['along']['spearman']:.2f} / {u['across']['spearman']:.2f}"
        )
        if "floor_for_95_pct_m" in u["along"]:
            lines.append(
                f"  systematic floor for 95 % within 2 std: sequence.spread_floor_m=[{u['along']['floor_for_95_pct_m']:.2f},"
                f"{u['across']['floor_for_95_pct_m']:.2f}] (now [{u['along']['spread_floor_m']:g},"
                f"{u['across']['spread_floor_m']:g}]; fit it on training drives)"
            )
    if "by_keyframes_before" in report:
        lines += ["", "Final estimate by the keyframes before it in its drive (what the fusion could read)"]
        bands = report["by_keyframes_before"].items()
        lines.append(format_table({f"{band} (n {r['n']})": r for band, r in bands if r["n"]}))
        d = report["drives"]
        lines.append(
            f"drives localized (every estimate within {d['threshold_m']:g} m from a keyframe on to the "
            f"drive's end): {d['localized_pct']:.0f} % of {d['n']}, from a median keyframe "
            f"{d['median_keyframes']:g}"
        )
    if "by_along_heading_change_pct" in report:
        lines += ["", _CHANGE_TITLE]
        bands = report["by_along_heading_change_pct"].items()
        # An empty band has no recall to print (the JSON keeps it, with n = 0).
        lines.append(format_table({f"{band} % (n {r['n']})": r for band, r in bands if r["n"]}))
    return "\n".join(lines)


_CHANGE_TITLE = (
    f"Final estimate by the share of the true BEV that changes under a {ALONG_HEADING_SHIFT_M:g} m shift "
    "along the heading (near 0: nothing in one keyframe places the car along its road)"
)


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
