import math

import pytest
import torch

from holo.metrics import IoUAccumulator, RangeIoU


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
