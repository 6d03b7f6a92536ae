import math

import pytest
import torch

from holo.metrics import IoUAccumulator, RangeIoU, along_heading_change


def test_iou_counts_only_the_pixels_it_is_told_to():
    target = torch.zeros(1, 1, 4, 4)
    target[..., :2, :] = 1
    pred = torch.ones(1, 1, 4, 4)  # right on the top half, wrong on the bottom half
    whole, top = IoUAccumulator(("road",)), IoUAccumulator(("road",))
    whole.update(pred, target)
    where = torch.zeros(4, 4, dtype=torch.bool)
    where[:2] = True
    top.update(pred, target, where)
    assert whole.compute()["road"] == pytest.approx(50.0) and top.compute()["road"] == pytest.approx(100.0)


def test_range_iou_sorts_pixels_by_their_distance_from_the_grid_centre():
    # 80 x 80 px at 0.5 m: the grid reaches 20 m on each side, 28 m at the corners.
    mpp, n = 0.5, 80
    c = (torch.arange(n) + 0.5 - n / 2) * mpp
    r = torch.hypot(c[:, None], c[None, :])
    target = torch.ones(1, 2, n, n)
    # Road predicted right within 10 m and nowhere beyond; building predicted everywhere but wrongly
    # placed beyond 20 m (target empty there).
    pred = torch.zeros(1, 2, n, n)
    pred[0, 0] = (r < 10).float()
    pred[0, 1] = 1.0
    target[0, 1] = (r < 20).float()
    acc = RangeIoU(("road", "building"), mpp)
    acc.update(pred, target)
    out = acc.compute()
    assert list(out) == ["0-10", "10-20", "20-30", "30-"]
    assert out["0-10"] == {"road": 100.0, "building": 100.0}
    assert out["10-20"]["road"] == 0.0 and out["10-20"]["building"] == 100.0
    assert out["20-30"]["building"] == 0.0 and out["20-30"]["road"] == 0.0
    assert all(math.isnan(v) for v in out["30-"].values())  # no pixel that far on this grid
    # Every pixel falls in exactly one band.
    total = sum(int(b.union[0]) for b in acc.bands)
    assert total == n * n


def test_along_heading_change_counts_the_pixels_a_shift_along_the_rows_changes():
    bev = torch.zeros(3, 2, 20, 20)
    bev[0, 1, :, 2:5] = 1.0  # a wall along the heading (the rows)
    bev[1, 1, 8:12, :] = 1.0  # a building across the road, 4 rows deep
    bev[2, 0, 8:12, :5] = 1.0  # a side road, a quarter of the width
    change = along_heading_change(bev, mpp=0.5, shift_m=2.5)  # 5 rows
    # Rows r of the 15 overlapping ones differ where exactly one of r and r - 5 is in 8-11: 8 rows.
    assert change.tolist() == pytest.approx([0.0, 100 * 8 / 15, 100 * 8 / 15 / 4])
    with pytest.raises(ValueError, match="not within the BEV's 20 rows"):
        along_heading_change(bev, mpp=0.25)  # 5 m is 20 rows
