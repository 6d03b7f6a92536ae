import math

import pytest
import torch

from holo.metrics.evaluation import EvalAccumulator


def batch_and_output(tile_estimate: torch.Tensor) -> tuple[dict, dict]:
    gt = torch.tensor([[10.0, 5.0, 0.5], [-3.0, 2.0, -1.0]], dtype=torch.float64)
    prior = gt + torch.tensor([[3.0, 4.0, 0.1], [0.0, -6.0, -0.2]], dtype=torch.float64)
    batch = {
        "pose_gt": gt,
        "pose_prior": prior,
        "bev_target": torch.zeros(2, 2, 4, 4),
        "map_target": torch.zeros(2, 2, 4, 4),
    }
    out = {
        "pose_tile": [tile_estimate],
        "bev_logits": torch.zeros(2, 2, 4, 4),
        "map_logits": torch.zeros(2, 2, 4, 4),
    }
    return out, batch


def test_report_carries_the_priors_own_errors():
    acc = EvalAccumulator()
    acc.update(*batch_and_output(torch.zeros(2, 3)))  # identity in the tile frame: the estimate is the prior
    rep = acc.report()
    assert rep["prior"]["ape_m"] == pytest.approx((5.0 + 6.0) / 2)
    assert rep["prior"]["aoe_deg"] == pytest.approx(math.degrees(0.15))
    assert rep["ape_m"] == pytest.approx(rep["prior"]["ape_m"]) and rep["prior"]["n"] == rep["n"] == 2


def test_the_text_report_says_when_a_single_iteration_has_no_confidence():
    from holo.train.evaluate import report_text

    acc = EvalAccumulator()
    for _ in range(2):
        acc.update(*batch_and_output(torch.zeros(2, 3)))
    rep = acc.report()
    assert rep["confidence_vs_error"] != rep["confidence_vs_error"]  # NaN: one iteration, nothing to rank by
    text = report_text(rep)
    assert "confidence vs position error: undefined" in text and "Spearman" not in text
    rep["confidence_vs_error"] = -0.42
    assert "Spearman -0.42" in report_text(rep)


def test_report_gives_bev_iou_by_range_when_the_grid_is_known():
    from holo.train.evaluate import report_text

    out, batch = batch_and_output(torch.zeros(2, 3))
    batch["bev_target"][:, 0] = 1.0  # road everywhere, predicted nowhere (logits 0 -> p 0.5, not > 0.5)
    plain, ranged = EvalAccumulator(), EvalAccumulator(bev_mpp=2.0)
    for acc in (plain, ranged):
        acc.update(out, batch)
    assert "bev_iou_by_range_m" not in plain.report()
    rep = ranged.report()
    # 4 x 4 px at 2 m: every pixel centre is within 10 m of the ego.
    assert rep["bev_iou_by_range_m"]["0-10"]["road"] == 0.0
    assert "BEV IoU by range, road / building: 0-10 m 0.0 / nan" in report_text(rep)


def test_the_coarse_row_is_shown_only_when_it_differs_from_the_final_estimate():
    from holo.train.evaluate import report_text

    acc = EvalAccumulator()
    acc.update(*batch_and_output(torch.zeros(2, 3)))
    rep = acc.report()
    metrics = {k: rep[k] for k in ("position_recall", "orientation_recall", "ape_m", "aoe_deg", "n")}
    assert "exhaustive search alone" not in report_text({**rep, "coarse": metrics})  # the search is final
    rounded = {**metrics, "ape_m": metrics["ape_m"] + 1e-6}  # the same estimate, read back in float32
    assert "exhaustive search alone" not in report_text({**rep, "coarse": rounded})
    assert "exhaustive search alone" in report_text({**rep, "coarse": {**metrics, "ape_m": 99.0}})


def test_report_splits_the_final_estimate_by_how_much_the_true_bev_changes_along_the_heading():
    from holo.train.evaluate import report_text

    out, batch = batch_and_output(torch.zeros(2, 3))  # the estimate is the prior: 5 m and 6 m off
    batch["bev_target"] = torch.zeros(2, 2, 20, 20)
    batch["bev_target"][0, 1, :, 2:5] = 1.0  # a wall along the heading: the same after any shift
    batch["bev_target"][1, 1, 8:12, :] = 1.0  # a building across it
    out["bev_logits"] = torch.zeros(2, 2, 20, 20)
    out["map_logits"] = batch["map_target"] = torch.zeros(2, 2, 20, 20)
    plain, acc = EvalAccumulator(), EvalAccumulator(bev_mpp=1.0)
    for a in (plain, acc):
        a.update(out, batch)
    assert "by_along_heading_change_pct" not in plain.report()
    bands = acc.report()["by_along_heading_change_pct"]
    assert list(bands) == ["0-1", "1-2", "2-5", "5-10", "10-"]
    assert bands["0-1"]["n"] == 1 and bands["0-1"]["ape_m"] == pytest.approx(5.0)
    # Shifted 5 m, 8 of the 15 overlapping rows differ (53 %).
    assert bands["10-"]["n"] == 1 and bands["10-"]["ape_m"] == pytest.approx(6.0)
    text = report_text(acc.report())
    assert "5 m shift along the heading" in text and "10- % (n 1)" in text
    assert (
        "1-2 % (n 0)" not in text and "nan" not in text.split("5 m shift along the heading")[1]
    )  # empty bands


def test_report_says_how_the_posterior_spread_matches_the_errors():
    from holo.train.evaluate import report_text

    out, batch = batch_and_output(torch.zeros(2, 3))  # the estimate is the prior
    # Sample 0 is (3, 4) m off at a true yaw of 0.5 rad, sample 1 (0, -6) m at -1 rad.
    acc = EvalAccumulator()
    acc.update({**out, "position_std_m": torch.tensor([[10.0, 0.1], [0.1, 10.0]])}, batch)
    # Along: 4.55 m within 2 x 10, 5.05 m not within 2 x 0.1; across: 2.07 m not, 3.24 m within.
    u = acc.report()["uncertainty"]
    assert u["along"]["within_2_std_pct"] == u["across"]["within_2_std_pct"] == 50.0
    assert u["along"]["median_std_m"] == pytest.approx(5.05)
    assert "posterior spread (along / across the heading): median std 5.05 / 5.05 m" in report_text(
        acc.report()
    )
    plain = EvalAccumulator()
    plain.update(out, batch)
    assert "uncertainty" not in plain.report()


def test_a_bev_shorter_than_the_shift_has_no_along_heading_split():
    short = EvalAccumulator(bev_mpp=1.0)  # 4 rows of 1 m: a 5 m shift leaves nothing to compare
    short.update(*batch_and_output(torch.zeros(2, 3)))
    rep = short.report()
    assert "by_along_heading_change_pct" not in rep and "bev_iou_by_range_m" in rep
