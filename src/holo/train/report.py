"""Results of several runs side by side: the paper's table (Markdown), noise intervals, paired
comparisons and the convergence figure."""

from __future__ import annotations

import json
import logging
from pathlib import Path

import numpy as np

from holo.errors import InputError
from holo.files import atomic_path
from holo.metrics import (
    CHANGE_BANDS_PCT,
    LocalizationMetrics,
    band_names,
    markdown_table,
    paired_difference,
    scene_bootstrap,
    stratified,
)
from holo.metrics.compare import MIN_BOOTSTRAP_SCENES
from holo.viz.localization import observability_figure
from holo.viz.training import (
    bev_figure,
    convergence_figure,
    final_iteration,
    mean_over_last,
    read_training_log,
)

log = logging.getLogger(__name__)

#: File a run's evaluation is read from (``holo eval ... --json RUN_DIR/eval.json``).
EVAL_FILE = "eval.json"
#: Figures ``benchmark_report`` writes beside results.md: pose-error curves, BEV-stage curves, errors
#: against how much the true BEV changes along the heading.
FIGURES = ("convergence.png", "bev_convergence.png", "observability.png")
#: Per-sample field of ``holo eval``'s samples that the observability table and figure read.
CHANGE_FIELD = "along_heading_change_pct"


def _read_eval(run_dir: Path) -> dict:
    path = run_dir / EVAL_FILE
    if not path.is_file():
        raise InputError(f"{path}: no evaluation (run `holo eval CONFIG --checkpoint ... --json {path}`)")
    try:
        report = json.loads(path.read_text())
    except json.JSONDecodeError as exc:
        raise InputError(f"{path}: not valid JSON ({exc})") from exc
    missing = [
        k
        for k in ("position_recall", "orientation_recall", "ape_m", "aoe_deg", "n")
        if not isinstance(report, dict) or k not in report
    ]
    if missing:
        raise InputError(f"{path}: not a holo eval report (no {', '.join(missing)})")
    return report


def _samples(report: dict, label: str) -> dict:
    if "samples" not in report:
        raise InputError(f"the evaluation of '{label}' has no per-sample errors (re-run holo eval)")
    return report["samples"]


def training_summary(curves: dict) -> dict:
    """Last logged step and the mean training errors over the last 10 % of the log (None where a run
    logged no pose errors, e.g. a BEV stage, or has no log at all)."""
    out: dict = {"steps": None, "train_pos_err_m": None, "train_yaw_err_deg": None}
    if curves:
        out["steps"] = max(int(steps[-1]) for steps, _ in curves.values()) + 1
    if has_pose_errors(curves):
        pos, yaw = final_iteration(curves, "train/pos_err_m"), final_iteration(curves, "train/yaw_err_deg")
        out["train_pos_err_m"], out["train_yaw_err_deg"] = mean_over_last(pos), mean_over_last(yaw)
    return out


def has_pose_errors(curves: dict) -> bool:
    """Whether a training log has the per-iteration position and yaw errors the figure draws."""
    return all(any(k.startswith(f"{p}/") for k in curves) for p in ("train/pos_err_m", "train/yaw_err_deg"))


def _verdict(d: dict, what: str) -> str:
    if d["hi"] < 0:
        return f"A lower {what}"
    if d["lo"] > 0:
        return f"B lower {what}"
    return f"{what} not distinguishable"


def comparison_lines(evals: dict[str, dict], pairs: list[tuple[str, str]]) -> list[str]:
    """Markdown rows of the paired differences A - B in APE and AOE, with scene-bootstrap 95 % intervals."""
    lines = [
        "| A vs B | ΔAPE A-B (m) [95 % interval] | ΔAOE A-B (°) [95 % interval] | verdict |",
        "|---|---:|---:|---|",
    ]
    for a, b in pairs:
        sa, sb = _samples(evals[a], a), _samples(evals[b], b)
        dp, do = paired_difference(sa, sb, "position_m"), paired_difference(sa, sb, "orientation_deg")
        if dp["scenes"] < MIN_BOOTSTRAP_SCENES:
            # Resampling 1-4 drives gives an interval that says nothing about another drive.
            log.warning(
                f"{a} vs {b}: {dp['scenes']} drive(s) in common; a drive bootstrap needs "
                f">= {MIN_BOOTSTRAP_SCENES}: no interval, no verdict"
            )
            lines.append(
                f"| {a} vs {b} | {dp['mean']:+.2f} [n/a] | {do['mean']:+.2f} [n/a] | no verdict: "
                f"{dp['scenes']} drive(s), the drive bootstrap needs >= {MIN_BOOTSTRAP_SCENES} |"
            )
            continue
        lines.append(
            f"| {a} vs {b} | {dp['mean']:+.2f} [{dp['lo']:+.2f}, {dp['hi']:+.2f}] | "
            f"{do['mean']:+.2f} [{do['lo']:+.2f}, {do['hi']:+.2f}] | "
            f"{_verdict(dp, 'APE')}; {_verdict(do, 'AOE')} |"
        )
    return lines


def _summary_lines(evals: dict[str, dict], logs: dict[str, dict]) -> list[str]:
    lines = [
        "| Method | steps | train position error (m) | train yaw error (°) "
        "| APE 95 % interval (m) | AOE 95 % interval (°) |",
        "|---|---:|---:|---:|---:|---:|",
    ]
    for label, curves in logs.items():
        s, smp = training_summary(curves), evals[label].get("samples")
        steps, pos, yaw = (
            "-" if s[k] is None else fmt.format(s[k])
            for k, fmt in (("steps", "{}"), ("train_pos_err_m", "{:.2f}"), ("train_yaw_err_deg", "{:.2f}"))
        )
        ape = aoe = "-"
        if smp:
            ape = "{:.2f} - {:.2f}".format(*scene_bootstrap(smp["position_m"], smp["scene"]))
            aoe = "{:.2f} - {:.2f}".format(*scene_bootstrap(smp["orientation_deg"], smp["scene"]))
        lines.append(f"| {label} | {steps} | {pos} | {yaw} | {ape} | {aoe} |")
    return lines


def observability_bands(evals: dict[str, dict]) -> dict[str, dict[str, dict]]:
    """Each run's final errors per band of the true BEV's change along the heading (``stratified`` over
    ``CHANGE_BANDS_PCT``), for the runs whose samples carry it."""
    bands = {}
    for label, r in evals.items():
        smp = r.get("samples", {})
        if CHANGE_FIELD in smp:
            errors = LocalizationMetrics(
                position_m=[np.asarray(smp["position_m"])],
                orientation_deg=[np.asarray(smp["orientation_deg"])],
            )
            bands[label] = stratified(errors, np.asarray(smp[CHANGE_FIELD]), CHANGE_BANDS_PCT)
    return bands


def observability_lines(bands: dict[str, dict[str, dict]]) -> list[str]:
    """Markdown rows of R@2m / R@5m / APE per band (``observability_bands``; none: no lines)."""
    if not bands:
        return []
    names = band_names(CHANGE_BANDS_PCT)
    lines = [
        "R@2m / R@5m (%) / APE (m) by the share of the true BEV that changes under a 5 m shift along the "
        "heading (near 0: one keyframe cannot place the car along its road):",
        "",
        "| Method | " + " | ".join(f"{b} %" for b in names) + " |",
        "|---|" + "---:|" * len(names),
    ]
    for label, per_band in bands.items():
        cells = [
            f"{r['position_recall']['2']:.1f} / {r['position_recall']['5']:.1f} / {r['ape_m']:.2f} (n {r['n']})"
            if r["n"]
            else "-"
            for r in per_band.values()
        ]
        lines.append(f"| {label} | " + " | ".join(cells) + " |")
    return lines


def benchmark_report(
    runs: dict[str, str | Path],
    out_dir: str | Path,
    curves: list[str] | None = None,
    compare: list[tuple[str, str]] | None = None,
) -> Path:
    """Write ``OUT/results.md`` (every run), ``OUT/convergence.png`` (the runs in ``curves``, or all
    that logged training pose errors; none: no figure) and, for BEV-stage runs (a BEV loss, no pose
    errors), ``OUT/bev_convergence.png``: their BEV loss and validation IoU.

    Each run directory holds ``eval.json`` and, for a training run, its log; a directory with only an
    evaluation (a shipped checkpoint's) or a log without pose errors (a BEV stage) is tabled and
    compared, with "-" for what it did not log, and left out of the figure. ``compare`` lists (A, B)
    pairs whose paired differences are tabled. Returns the Markdown file.
    """
    out_dir = Path(out_dir)
    unknown = (set(curves or []) | {x for pair in compare or [] for x in pair}) - set(runs)
    if unknown:
        raise InputError(f"--curves/--compare name runs that are not reported: {sorted(unknown)}")
    evals, logs = {}, {}
    for label, run in runs.items():
        evals[label], logs[label] = _read_eval(Path(run)), read_training_log(run, required=False)
    undrawable = [k for k in curves or [] if not has_pose_errors(logs[k])]
    if undrawable:
        raise InputError(f"--curves: {undrawable} logged no training pose errors to draw")
    sizes = sorted({r["n"] for r in evals.values()})
    rows = dict(evals)
    # Evaluations fix the priors per sample, so every run of a split shares them.
    prior = next((r["prior"] for r in evals.values() if "prior" in r), None)
    if prior:
        rows["prior (no localization)"] = prior
    lines = [markdown_table(rows), "", f"Samples evaluated per run: {', '.join(map(str, sizes))}.", ""]
    lines += _summary_lines(evals, logs)
    lines += [
        "",
        "Training errors: final iteration, mean over the last 10 % of the logged steps. Intervals: "
        "bootstrap over the validation scenes (whole drives resampled, 2,000 draws).",
    ]
    if compare:
        lines += ["", *comparison_lines(evals, compare), ""]
        lines.append(
            "Paired over the same samples and priors; a difference whose interval contains 0 is within "
            "the noise of this validation set."
        )
    bands = observability_bands(evals)
    if bands:
        lines += ["", *observability_lines(bands)]
    out_dir.mkdir(parents=True, exist_ok=True)
    drawn = {k: logs[k] for k in (curves or runs) if has_pose_errors(logs[k])}
    bev_stages = {k: (c, 0) for k, c in logs.items() if "train/bce_bev" in c and not has_pose_errors(c)}
    for name, draw, these in ((FIGURES[0], convergence_figure, drawn), (FIGURES[1], bev_figure, bev_stages)):
        if these:
            draw(these, out_dir / name)
        else:  # a figure of earlier runs left there would pass for these runs'
            (out_dir / name).unlink(missing_ok=True)
    if bands:
        samples = {k: evals[k]["samples"] for k in bands}
        observability_figure(samples, bands, out_dir / FIGURES[2], CHANGE_FIELD)
    else:
        (out_dir / FIGURES[2]).unlink(missing_ok=True)
    md = out_dir / "results.md"
    with atomic_path(md) as tmp:
        tmp.write_text("\n".join(lines) + "\n")
    return md
