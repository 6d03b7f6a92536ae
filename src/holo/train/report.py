"""Results of several runs side by side: the paper's table (Markdown) and the convergence figure."""

from __future__ import annotations

import json
import os
import tempfile
from pathlib import Path

from holo.errors import InputError
from holo.metrics import markdown_table
from holo.viz.training import convergence_figure, final_iteration, mean_over_last, read_training_log

#: File a run's evaluation is read from (``holo eval ... --json RUN_DIR/eval.json``).
EVAL_FILE = "eval.json"


def _read_eval(run_dir: Path) -> dict:
    path = run_dir / EVAL_FILE
    if not path.is_file():
        raise InputError(f"{path}: no evaluation (run `holo eval CONFIG --checkpoint ... --json {path}`)")
    try:
        return json.loads(path.read_text())
    except json.JSONDecodeError as exc:
        raise InputError(f"{path}: not valid JSON ({exc})") from exc


def training_summary(curves: dict) -> dict:
    """Last logged step and the mean training errors over the last 10 % of the log."""
    pos, yaw = final_iteration(curves, "train/pos_err_m"), final_iteration(curves, "train/yaw_err_deg")
    return {
        "steps": int(pos[0][-1]) + 1,
        "train_pos_err_m": mean_over_last(pos),
        "train_yaw_err_deg": mean_over_last(yaw),
    }


def benchmark_report(
    runs: dict[str, str | Path], out_dir: str | Path, curves: list[str] | None = None
) -> Path:
    """Write ``OUT/results.md`` (table of every run) and ``OUT/convergence.png`` (runs in ``curves``).

    Each run directory holds the training log and ``eval.json``; returns the Markdown file.
    """
    out_dir = Path(out_dir)
    evals, logs = {}, {}
    for label, run in runs.items():
        run = Path(run)
        evals[label], logs[label] = _read_eval(run), read_training_log(run)
    unknown = set(curves or []) - set(runs)
    if unknown:
        raise InputError(f"--curves names runs that are not reported: {sorted(unknown)}")
    sizes = {r["n"] for r in evals.values()}
    lines = [markdown_table(evals), ""]
    lines.append(f"Samples evaluated per run: {', '.join(str(n) for n in sorted(sizes))}.")
    lines += [
        "",
        "| Method | steps | train position error (m) | train yaw error (°) |",
        "|---|---:|---:|---:|",
    ]
    for label, c in logs.items():
        s = training_summary(c)
        lines.append(
            f"| {label} | {s['steps']} | {s['train_pos_err_m']:.2f} | {s['train_yaw_err_deg']:.2f} |"
        )
    lines.append("")
    lines.append("Training errors: final iteration, mean over the last 10 % of the logged steps.")
    out_dir.mkdir(parents=True, exist_ok=True)
    convergence_figure({k: logs[k] for k in (curves or runs)}, out_dir / "convergence.png")
    md = out_dir / "results.md"
    fd, tmp = tempfile.mkstemp(dir=out_dir, suffix=".md")
    with os.fdopen(fd, "w") as f:
        f.write("\n".join(lines) + "\n")
    os.replace(tmp, md)
    return md
