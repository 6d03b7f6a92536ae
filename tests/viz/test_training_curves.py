import json

import numpy as np
import pytest

from holo.cli.main import main
from holo.errors import InputError
from holo.train.report import benchmark_report, training_summary
from holo.viz.training import bev_figure, convergence_figure, final_iteration, read_training_log, smooth


def write_log(run, version: int, rows: list[dict]) -> None:
    path = run / "csv" / f"version_{version}" / "metrics.csv"
    path.parent.mkdir(parents=True)
    cols = sorted({k for r in rows for k in r})
    lines = [",".join(cols)] + [",".join(str(r.get(c, "")) for c in cols) for r in rows]
    path.write_text("\n".join(lines) + "\n")


def fake_run(run, iters: int, scale: float) -> None:
    """Two log versions (a resume at step 20 that repeats step 20) and a validation row."""

    def row(step):
        r = {"step": step, "epoch": 0}
        for i in range(iters):
            r[f"train/pos_err_m/{i}"] = scale * (100 - step) / (i + 1)
            r[f"train/yaw_err_deg/{i}"] = scale * 0.1 * (100 - step) / (i + 1)
        return r

    write_log(run, 0, [row(s) for s in (0, 10, 20)] + [{"step": 20, "epoch": 0, "val/R@5m": 1.0}])
    write_log(run, 1, [row(s) for s in (20, 30, 40)] + [{"step": 40, "epoch": 1, "val/R@5m": 7.5}])


def test_logs_of_a_resumed_run_are_merged_by_step(tmp_path):
    fake_run(tmp_path, iters=3, scale=1.0)
    curves = read_training_log(tmp_path)
    steps, vals = final_iteration(curves, "train/pos_err_m")
    np.testing.assert_array_equal(steps, [0, 10, 20, 30, 40])
    np.testing.assert_allclose(vals, (100 - steps) / 3)
    np.testing.assert_array_equal(curves["val/R@5m"][1], [1.0, 7.5])
    assert "epoch" not in curves
    s = training_summary(curves)
    assert s["steps"] == 41 and s["train_pos_err_m"] == pytest.approx(60 / 3)
    with pytest.raises(InputError, match="no training log"):
        read_training_log(tmp_path / "missing")
    with pytest.raises(InputError, match="train/loss"):
        final_iteration(curves, "train/loss")


def test_smooth_is_a_trailing_mean_of_the_same_length():
    np.testing.assert_allclose(smooth(np.array([1.0, 3.0, 5.0, 7.0]), 2), [1.0, 2.0, 4.0, 6.0])
    np.testing.assert_allclose(smooth(np.arange(5.0), 1), np.arange(5.0))


def test_convergence_figure_is_a_png(tmp_path):
    fake_run(tmp_path / "a", 6, 1.0)
    out = convergence_figure({"a": read_training_log(tmp_path / "a")}, tmp_path / "fig.png")
    assert out.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def eval_json(ape: float, scenes: int = 4) -> dict:
    """``scenes`` drives of 3 samples, errors ape / ape + 0.1 / ape + 0.2 m in each."""
    rec = {"1": 10.0, "2": 20.0, "5": 50.0, "10": 90.0}
    n = 3 * scenes
    samples = {
        "token": [f"t{i}" for i in range(n)],
        "scene": [f"s{i // 3}" for i in range(n)],
        "position_m": [ape + 0.1 * (i % 3) for i in range(n)],
        "orientation_deg": [1.5] * n,
    }
    return {
        "n": n,
        "position_recall": rec,
        "orientation_recall": rec,
        "ape_m": ape,
        "aoe_deg": 1.5,
        "samples": samples,
    }


def test_report_tables_every_run_and_draws_the_chosen_ones(tmp_path, capsys):
    for name, scale in (("homo", 1.0), ("pose", 2.0)):
        fake_run(tmp_path / name, 1, scale)
        (tmp_path / name / "eval.json").write_text(json.dumps(eval_json(3.0 * scale, scenes=6)))
    md = benchmark_report({"Homography": tmp_path / "homo", "Pose": tmp_path / "pose"}, tmp_path / "out")
    text = md.read_text()
    assert (
        "| Homography | 10.00 | 20.00 | 50.00 | 90.00 | 10.00 | 20.00 | 50.00 | 90.00 | 3.00 | 1.50 |" in text
    )
    assert "| Pose | 41 | 120.00 | 12.00 | 6.10 - 6.10 | 1.50 - 1.50 |" in text
    md = benchmark_report(
        {"Homography": tmp_path / "homo", "Pose": tmp_path / "pose"},
        tmp_path / "out",
        compare=[("Homography", "Pose")],
    )
    assert (
        "| Homography vs Pose | -3.00 [-3.00, -3.00] | +0.00 [+0.00, +0.00] | A lower APE; AOE not distinguishable |"
        in md.read_text()
    )
    assert (tmp_path / "out" / "convergence.png").is_file()
    argv = ["report", f"H={tmp_path / 'homo'}", f"P={tmp_path / 'pose'}", "--out", str(tmp_path / "cli")]
    assert main([*argv, "--curves", "H", "--compare", "P", "H"]) == 0
    assert "| P vs H | +3.00" in capsys.readouterr().out
    # Too few drives for a drive bootstrap: the difference, no interval and no verdict, and a warning.
    (tmp_path / "pose" / "eval.json").write_text(json.dumps(eval_json(6.0, scenes=2)))
    assert main([*argv, "--compare", "P", "H"]) == 0
    captured = capsys.readouterr()
    assert "| P vs H | +3.00 [n/a] | +0.00 [n/a] | no verdict: 2 drive(s)" in captured.out
    assert "a drive bootstrap needs >= 5" in captured.err
    assert main(["report", str(tmp_path / "homo"), "--out", str(tmp_path / "x")]) == 1
    assert "LABEL=RUN_DIR" in capsys.readouterr().err
    (tmp_path / "pose" / "eval.json").unlink()
    with pytest.raises(InputError, match="no evaluation"):
        benchmark_report({"Pose": tmp_path / "pose"}, tmp_path / "out")
    for wrong in ([1, 2], {"n": 3}):  # a list, and a dict that holds no metrics
        (tmp_path / "pose" / "eval.json").write_text(json.dumps(wrong))
        with pytest.raises(InputError, match=r"eval\.json: not a holo eval report"):
            benchmark_report({"Pose": tmp_path / "pose"}, tmp_path / "out")
    with pytest.raises(InputError, match="not reported"):
        benchmark_report({"Homography": tmp_path / "homo"}, tmp_path / "out", compare=[("Homography", "X")])
    with pytest.raises(InputError, match="not reported"):
        benchmark_report({"Homography": tmp_path / "homo"}, tmp_path / "out", curves=["Pose"])


def test_bev_figure_draws_a_bev_stage_after_the_run_it_started_from(tmp_path):
    rows = [{"step": s, "epoch": 0, "train/bce_bev": 0.5 - s / 1000} for s in range(0, 50, 10)]
    write_log(
        tmp_path / "bev",
        0,
        [*rows, {"step": 40, "epoch": 0, "val/iou_bev_road": 60.0, "val/iou_bev_building": 70.0}],
    )
    fake_run(tmp_path / "pose", 6, 1.0)
    logs = {"bev": (read_training_log(tmp_path / "bev"), 40)}
    out = bev_figure(logs, tmp_path / "bev.png", title="t")
    assert out.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    with pytest.raises(InputError, match="no 'train/bce_bev'"):
        bev_figure({**logs, "pose": (read_training_log(tmp_path / "pose"), 0)}, tmp_path / "x.png")


def test_report_pairs_a_bev_stage_with_an_evaluation_that_has_no_training_log(tmp_path, capsys):
    bev, shipped = tmp_path / "bev", tmp_path / "shipped"
    rows = [{"step": s, "epoch": 0, "train/bce_bev": 0.5 - s / 1000} for s in range(0, 50, 10)]
    write_log(bev, 0, rows)
    shipped.mkdir()
    (bev / "eval.json").write_text(json.dumps(eval_json(2.0, scenes=6)))
    (shipped / "eval.json").write_text(json.dumps(eval_json(3.0, scenes=6)))
    out = tmp_path / "out"
    out.mkdir()
    (out / "convergence.png").write_bytes(b"stale")
    md = benchmark_report({"BEV": bev, "shipped": shipped}, out, compare=[("BEV", "shipped")])
    text = md.read_text()
    assert "| BEV | 41 | - | - | 2.10 - 2.10 | 1.50 - 1.50 |" in text
    assert "| shipped | - | - | - | 3.10 - 3.10 | 1.50 - 1.50 |" in text
    assert "| BEV vs shipped | -1.00 [-1.00, -1.00]" in text
    assert not (out / "convergence.png").exists()  # nothing to draw, and no stale figure passes for it
    assert (out / "bev_convergence.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"  # the BEV stage's own
    assert main(["report", f"B={bev}", f"S={shipped}", "--out", str(out)]) == 0
    assert (
        capsys.readouterr()
        .err.rstrip()
        .endswith(f"wrote {out / 'results.md'}, {out / 'bev_convergence.png'}")
    )
    benchmark_report({"shipped": shipped}, out)
    assert not (out / "bev_convergence.png").exists()
    with pytest.raises(InputError, match=r"--curves: \['shipped'\] logged no training pose errors"):
        benchmark_report({"BEV": bev, "shipped": shipped}, out, curves=["shipped"])


def test_report_tables_and_draws_errors_by_the_true_bevs_change_along_the_heading(tmp_path):
    ev = eval_json(3.0)  # 12 samples, errors 3.0 / 3.1 / 3.2 m
    ev["samples"]["position_m"][:4] = [0.5, 1.5, 4.0, 0.2]
    ev["samples"]["along_heading_change_pct"] = [0.5, 0.2, 0.9, 30.0] + [3.0] * 8
    (tmp_path / "seen").mkdir()
    (tmp_path / "seen" / "eval.json").write_text(json.dumps(ev))
    (tmp_path / "plain").mkdir()
    (tmp_path / "plain" / "eval.json").write_text(json.dumps(eval_json(2.0)))
    out = tmp_path / "out"
    text = benchmark_report({"seen": tmp_path / "seen", "plain": tmp_path / "plain"}, out).read_text()
    # 0-1 %: errors 0.5, 1.5, 4.0 m; 2-5 %: the eight 3.x m; 10- %: 0.2 m; plain has no such field.
    assert (
        "| seen | 66.7 / 100.0 / 2.00 (n 3) | - | 0.0 / 100.0 / 3.11 (n 8) | - | 100.0 / 100.0 / 0.20 (n 1) |"
        in text
    )
    assert "| plain |" not in text.split("R@2m / R@5m (%) / APE (m) by the share")[1]
    assert (out / "observability.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    benchmark_report({"plain": tmp_path / "plain"}, out)
    assert not (out / "observability.png").exists()
