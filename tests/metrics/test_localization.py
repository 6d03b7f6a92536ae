import math

import numpy as np
import pytest
import torch

from holo.metrics import IoUAccumulator, LocalizationMetrics, format_table, pose_errors, stratified


def test_known_errors_including_yaw_across_pi():
    gt = torch.tensor([[0.0, 0.0, 0.0], [10.0, 10.0, math.pi / 2], [0.0, 0.0, math.radians(179.0)]])
    pred = torch.tensor([[3.0, 4.0, 0.1], [11.0, 12.0, math.pi / 2], [0.0, 0.0, math.radians(-179.0)]])
    e = pose_errors(pred, gt)
    np.testing.assert_allclose(e.position_m, [5.0, math.sqrt(5.0), 0.0], atol=1e-6)
    np.testing.assert_allclose(e.orientation_deg, [math.degrees(0.1), 0.0, 2.0], atol=1e-4)
    # Heading east: x error is longitudinal. Heading north: x error is lateral.
    np.testing.assert_allclose(e.longitudinal_m, [3.0, 2.0, 0.0], atol=1e-6)
    np.testing.assert_allclose(e.lateral_m, [4.0, 1.0, 0.0], atol=1e-6)
    # Signed: heading north, an estimate 1 m east of the truth lies 1 m to its right.
    np.testing.assert_allclose(e.forward_m, [3.0, 2.0, 0.0], atol=1e-6)
    np.testing.assert_allclose(e.left_m, [4.0, -1.0, 0.0], atol=1e-6)
    m = LocalizationMetrics()
    m.update(pred, gt)
    assert m.compute()["bias_left_m"] == pytest.approx(1.0) and m.compute()[
        "bias_forward_m"
    ] == pytest.approx(5 / 3)


def test_recall_is_strictly_below_threshold_and_means():
    m = LocalizationMetrics()
    gt = torch.zeros(4, 3, dtype=torch.float64)
    pred = torch.tensor(
        [[1.0, 0, 0], [0.5, 0, 0], [4.9, 0, 0], [20.0, 0, math.radians(3.0)]], dtype=torch.float64
    )
    m.update(pred, gt)
    r = m.compute()
    assert r["n"] == 4
    assert r["position_recall"] == {"1": 25.0, "2": 50.0, "5": 75.0, "10": 75.0}
    assert r["orientation_recall"] == {"1": 75.0, "2": 75.0, "5": 100.0, "10": 100.0}
    assert r["ape_m"] == pytest.approx((1 + 0.5 + 4.9 + 20) / 4)
    assert r["aoe_deg"] == pytest.approx(0.75)


def test_merge_equals_single_pass():
    rng = np.random.default_rng(0)
    pred, gt = rng.normal(size=(50, 3)) * 5, rng.normal(size=(50, 3)) * 5
    whole = LocalizationMetrics()
    whole.update(pred, gt)
    a, b = LocalizationMetrics(), LocalizationMetrics()
    a.update(pred[:20], gt[:20])
    b.update(pred[20:], gt[20:])
    assert a.merge(b).compute() == whole.compute()


def test_table_layout():
    m = LocalizationMetrics()
    m.update(torch.zeros(2, 3), torch.zeros(2, 3))
    text = format_table({"HOLO": m.compute()}, title="val")
    assert text.splitlines()[0] == "val"
    assert "R@1m" in text and "R@10°" in text and "APE(m)" in text
    assert "100.00" in text.splitlines()[-1]
    # A name longer than the default column keeps every number under its header.
    lines = format_table(
        {"HOLO, sequence of 8 past keyframes": m.compute(), "prior": m.compute()}
    ).splitlines()
    assert len({len(line) for line in lines}) == 1
    assert lines[0].index("APE(m)") + len("APE(m)") == lines[2].index(" 0.00") + len(" 0.00")


def test_iou():
    acc = IoUAccumulator(("road", "building"))
    target = torch.zeros(1, 2, 4, 4)
    target[0, 0, :2] = 1
    prob = torch.zeros(1, 2, 4, 4)
    prob[0, 0, :1] = 0.9
    acc.update(prob, target)
    iou = acc.compute()
    assert iou["road"] == pytest.approx(50.0)
    assert math.isnan(iou["building"])


def test_stratified_puts_each_sample_in_the_band_of_its_key():
    m = LocalizationMetrics()
    gt = torch.zeros(4, 3, dtype=torch.float64)
    m.update(torch.tensor([[0.5, 0, 0], [3.0, 0, 0], [0, 7.0, 0], [0, 0, 0.1]], dtype=torch.float64), gt)
    bands = stratified(m, np.array([0.0, 1.0, 9.99, 50.0]), (0.0, 1.0, 10.0, math.inf))
    assert [b["n"] for b in bands.values()] == [1, 2, 1]  # an edge belongs to the band above it
    assert bands["1-10"]["ape_m"] == pytest.approx(5.0) and bands["1-10"]["position_recall"]["5"] == 50.0
    assert bands["10-"]["ape_m"] == pytest.approx(0.0)
    with pytest.raises(ValueError, match="3 keys for 4 samples"):
        stratified(m, np.zeros(3), (0.0, math.inf))


def test_a_drive_is_localized_from_the_keyframe_after_its_last_miss():
    from holo.metrics import drive_summary, localized_from

    assert localized_from(np.array([5.0, 0.5, 3.0, 1.0, 1.9])) == 3
    assert localized_from(np.array([0.1, 0.2])) == 0
    assert localized_from(np.array([0.1, 2.0])) is None  # 2.0 is not within 2 m (recalls are strict)
    assert localized_from(np.array([0.1, np.nan])) is None
    s = drive_summary(["a", "b", "a", "b", "a"], np.array([0, 0, 2, 1, 1]), np.array([9, 9, 0.5, 9, 0.1]))
    # Drive a in time order: 9, 0.1, 0.5 -> localized from keyframe 1; drive b never.
    assert s["localized_from"] == {"a": 1, "b": None}
    assert s["localized_pct"] == 50.0 and s["median_keyframes"] == 1.0 and s["n"] == 2


def test_the_floor_for_coverage_covers_what_it_says():
    from holo.metrics import floor_for_coverage

    e, s = np.array([1.0, 2.0, 3.0, 4.0]), np.zeros(4)
    assert floor_for_coverage(e, s, 0.95) == pytest.approx(2.0)  # the largest error needs 4 / 2
    assert floor_for_coverage(e, np.full(4, 5.0)) == 0.0  # wide enough already
    rng = np.random.default_rng(0)
    e, s = rng.normal(0, 3, 500), rng.uniform(0.1, 1.0, 500)
    f = floor_for_coverage(e, s)
    assert (np.abs(e) < 2 * np.sqrt(s**2 + f**2)).mean() >= 0.95
    assert (np.abs(e) < 2 * np.sqrt(s**2 + (0.95 * f) ** 2)).mean() < 0.95  # and no wider than needed
