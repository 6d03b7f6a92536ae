"""The figures' content: labelled axes on small runs, one panel per class and row, bad input refused."""

from __future__ import annotations

import importlib.util
from pathlib import Path

import numpy as np
import pytest

import holo.viz.bev as bev_viz
import holo.viz.localization as loc_viz
from holo.geometry import GridSpec


@pytest.fixture
def drawn(monkeypatch):
    """Replace a module's save_figure by one that draws the figure and keeps it."""
    figures = []

    def keep(fig, path, dpi=110):
        fig.canvas.draw()
        figures.append(fig)
        return Path(path)

    def patch(module):
        monkeypatch.setattr(module, "save_figure", keep)
        return figures

    return patch


def _labels_in_view(axis) -> list[str]:
    lo, hi = sorted(axis.get_view_interval())
    return [
        t.get_text()
        for t, v in zip(axis.get_majorticklabels(), axis.get_majorticklocs(), strict=True)
        if lo <= v <= hi and t.get_text()
    ]


def test_observability_scatter_labels_both_axes_on_a_run_that_spans_one_decade(drawn, tmp_path):
    figures = drawn(loc_viz)
    samples = {"run": {"change_pct": [0.2, 0.5, 0.9, 3.0, 3.1], "position_m": [0.5, 1.5, 4.0, 0.7, 0.9]}}
    bands = {
        "run": {
            "0-1": {"position_recall": {"2": 66.7}, "n": 3},
            "2-5": {"position_recall": {"2": 100.0}, "n": 2},
        }
    }
    loc_viz.observability_figure(samples, bands, tmp_path / "o.png", "change_pct")
    scatter = figures[0].axes[0]
    assert len(_labels_in_view(scatter.xaxis)) >= 3
    assert _labels_in_view(scatter.yaxis) == ["0.5", "1", "2"]


def test_bev_comparison_draws_prediction_and_truth_per_class_with_one_colour_bar(drawn, tmp_path):
    figures = drawn(bev_viz)
    grid, rng = GridSpec(64, 64, 0.5), np.random.default_rng(0)
    rows = [(f"row {k}", rng.random((2, 64, 64)), (rng.random((2, 64, 64)) > 0.5) * 1.0) for k in range(3)]
    bev_viz.bev_comparison_figure(rows, grid, ["road", "building"], tmp_path / "b.png", ring_m=10.0)
    fig = figures[0]
    assert len(fig.axes) == 3 * 4 + 1  # the panels and the colour bar
    assert [a.get_title() for a in fig.axes[:4]] == [
        "predicted: road", "truth: road", "predicted: building", "truth: building"
    ]  # fmt: skip
    assert [fig.axes[4 * k].get_ylabel() for k in range(3)] == ["row 0", "row 1", "row 2"]
    legend = [t.get_text() for t in fig.legends[0].get_texts()]
    assert legend == ["ego, facing up", "10 m from the ego"]


def test_bev_comparison_refuses_a_prediction_without_the_named_classes(tmp_path):
    rows = [("k", np.zeros((3, 8, 8)), np.zeros((3, 8, 8)))]
    with pytest.raises(ValueError, match=r"row 'k'.*\[2, H, W\] for classes \['road', 'building'\]"):
        bev_viz.bev_comparison_figure(rows, GridSpec(8, 8, 0.5), ["road", "building"], tmp_path / "b.png")


def test_far_range_script_picks_the_largest_misses_one_per_drive():
    path = Path(__file__).resolve().parents[2] / "benchmarks" / "far_range.py"
    spec = importlib.util.spec_from_file_location("far_range", path)
    far_range = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(far_range)
    samples = {
        "token": list("abcde"),
        "scene": ["s1", "s1", "s2", "s3", "s2"],
        "position_m": [9, 8, 7, 1, 20],
    }
    assert far_range.largest_misses(samples, 2) == [("e", 20.0), ("a", 9.0)]
    assert far_range.largest_misses(samples, 5) == [("e", 20.0), ("a", 9.0), ("d", 1.0)]
