"""The candidates of holo's exhaustive matchers (holo.models.pose_volume): the prior's support."""

from __future__ import annotations

import math

import numpy as np
import pytest
import torch
from hypothesis import given, settings
from hypothesis import strategies as st

from holo.data.priors import sample_prior
from holo.errors import InputError
from holo.geometry import SE2, GridSpec
from holo.models.pose_volume import PoseVolume, batch_prior_yaw

BEV, MAP = GridSpec(64, 64, 1.0), GridSpec(128, 128, 1.0)


def _volume(support: str, margin: float = 0.0) -> PoseVolume:
    return PoseVolume(BEV, MAP, 30.0, 30.0, translation_margin_m=margin, support=support)


def _cell(vol: PoseVolume, f: float, l: float) -> tuple[int, int]:
    """Row, column of the shift that puts the ego at (forward f, left l) metres in the tile."""
    return round(-f / MAP.mpp) + vol.shift_px, round(-l / MAP.mpp) + vol.shift_px


@pytest.mark.parametrize(
    ("yaw_deg", "f", "l", "inside"),
    [
        (0.0, 30.0, 30.0, True),  # tile axes are the world's: the square's corner
        (0.0, 31.0, 0.0, False),
        (90.0, 0.0, -30.0, True),  # heading north: left is west, the square's edge
        (45.0, 42.0, 0.0, True),  # heading north-east: 42 m ahead is (29.7, 29.7) m east, north
        (45.0, 30.0, 30.0, False),  # ... and (f, l) = (30, 30) is 42.4 m north
        (-30.0, -25.0, 20.0, True),  # (-11.65, 29.82) m
        (-30.0, -20.0, 25.0, False),  # (-4.82, 31.65) m
    ],
)
def test_box_support_known_values(yaw_deg, f, l, inside):
    vol = _volume("box")
    i, j = _cell(vol, f, l)
    out = vol.outside(torch.tensor([math.radians(yaw_deg)]), torch.device("cpu"))
    assert out.shape == (1, 1, *vol.volume_shape[1:])
    assert bool(out[0, 0, i, j]) is not inside
    # The disk holds the square at every heading: a candidate of the box is one of the disk.
    assert not _volume("disk").outside(None, torch.device("cpu"))[0, 0, i, j] or not inside


def test_box_is_the_disk_without_a_prior_yaw_and_a_rotated_square_with_one():
    box, disk = _volume("box", 3.0), _volume("disk", 3.0)
    cpu = torch.device("cpu")
    assert torch.equal(box.outside(None, cpu), disk.outside(None, cpu))
    yaws = torch.tensor([0.0, 0.3, -1.2, math.pi])
    inside = ~box.outside(yaws, cpu)[:, 0]
    assert not (inside & disk.outside(None, cpu)[0, 0]).any()
    # Each is the square of half-side a = 33 m cut by the disk of R = 30·√2 + 3 m: the same count of cells
    # at every heading, its area to the rounding (per quadrant: a·b + ∫_b^a √(R² - x²) dx, b = √(R² - a²)).
    a, r = 33.0, 30 * math.sqrt(2) + 3
    b = math.sqrt(r * r - a * a)
    prim = lambda x: 0.5 * (x * math.sqrt(r * r - x * x) + r * r * math.asin(x / r))  # noqa: E731
    area = 4 * (a * b + prim(a) - prim(b))
    counts = inside.flatten(1).sum(1).double()
    assert ((counts - area).abs() / area < 0.03).all()
    assert (counts < 0.75 * (~disk.outside(None, cpu)).sum()).all()


@settings(max_examples=30, deadline=None)
@given(
    seed=st.integers(0, 2**31 - 1),
    x=st.floats(-1e4, 1e4),
    y=st.floats(-1e4, 1e4),
    yaw=st.floats(-math.pi, math.pi),
)
def test_every_prior_holo_draws_keeps_the_truth_inside_the_box(seed, x, y, yaw):
    """Round trip through holo's frames: the true pose in the prior's tile (prior⁻¹ ∘ truth) lies in the
    box oriented by the prior's yaw, its nearest cell too (a margin of half a cell's diagonal), and the
    refined winner of a volume peaked there is the truth."""
    vol = _volume("box", margin=MAP.mpp / math.sqrt(2))
    prior = sample_prior((x, y, yaw), 30.0, 30.0, np.random.default_rng(seed))
    prior_t = torch.tensor([prior], dtype=torch.float64)
    rel = SE2(prior_t).inverse().compose(SE2(torch.tensor([[x, y, yaw]], dtype=torch.float64))).data
    idx, ok = vol.cell_of(rel.float())
    assert bool(ok[0])
    n_yaw, ns, _ = vol.volume_shape
    outside = vol.outside(batch_prior_yaw({"pose_prior": prior_t}), torch.device("cpu"))
    assert not bool(outside.flatten()[int(idx[0]) % (ns * ns)])
    score = torch.zeros(1, n_yaw * ns * ns)
    score[0, idx[0]] = 1.0
    pose, _, _ = vol.refine(vol.mask(score.view(1, n_yaw, ns, ns), prior_t[:, 2]))
    assert (pose[0, :2].double() - rel[0, :2]).norm() <= MAP.mpp * math.sqrt(0.5) + 1e-6


def test_box_search_passes_over_a_decoy_the_disk_takes():
    """Heading north-east, a decoy at (f, l) = (30, 30) m is 42 m north of the prior: off the box, on the
    disk. The box search returns the truth, the disk search the decoy."""
    n_yaw = _volume("box").volume_shape[0]
    prior_yaw = torch.tensor([math.radians(45.0)])
    for support, want in (("box", (10.0, -5.0)), ("disk", (30.0, 30.0))):
        vol = _volume(support)
        ns = vol.volume_shape[1]
        score = torch.zeros(1, n_yaw, ns, ns)
        score[0, n_yaw // 2][_cell(vol, 10.0, -5.0)] = 1.0  # the truth
        score[0, n_yaw // 2][_cell(vol, 30.0, 30.0)] = 2.0  # a decoy off the prior's support
        pose, _, _ = vol.refine(vol.mask(score, prior_yaw))
        assert pose[0, :2].tolist() == pytest.approx(want, abs=1e-6)


def test_batch_prior_yaw_and_bad_support():
    assert batch_prior_yaw({}) is None
    prior = torch.tensor([[1.0, 2.0, 0.5], [3.0, 4.0, -2.0]], dtype=torch.float64)
    assert batch_prior_yaw({"pose_prior": prior}).tolist() == [0.5, -2.0]
    with pytest.raises(InputError, match="support must be one of box, disk, got 'square'"):
        _volume("square")


@pytest.mark.parametrize(
    ("yaw", "along_is_forward"), [(0.0, True), (math.pi / 2, False), (-math.pi / 2, False)]
)
def test_position_spread_of_a_posterior_uniform_along_a_line(yaw, along_is_forward):
    """Eleven equally likely cells 1 m apart on the forward axis, at several yaws: a standard deviation
    of sqrt((11² - 1) / 12) m along that axis and none across it, read along the given heading."""
    vol = _volume("disk")
    r = vol.shift_px
    score = torch.full((1, *vol.volume_shape), float("-inf"))
    score[0, :3, r - 5 : r + 6, r] = 4.0  # three yaws, one column: the yaws are marginalised
    std = vol.position_spread(score, torch.tensor([yaw]))[0]
    line = math.sqrt((11**2 - 1) / 12) * MAP.mpp
    want = torch.tensor([line, 0.0] if along_is_forward else [0.0, line])
    torch.testing.assert_close(std, want, atol=1e-4, rtol=1e-4)
    # A single cell is certain; a temperature that flattens two cells 10 m apart spreads them 5 m.
    one = torch.full_like(score, float("-inf"))
    one[0, 0, r, r] = 0.0
    assert vol.position_spread(one, torch.zeros(1)).abs().max() < 1e-6
    two = one.clone()
    two[0, 0, r + 10, r] = 0.0
    torch.testing.assert_close(vol.position_spread(two, torch.zeros(1))[0], torch.tensor([5.0, 0.0]))


def test_sample_reads_the_candidates_and_interpolates_between_them():
    """A pose on a candidate reads its score, one halfway to the next shift or yaw the mean of the two;
    outside the support or the searched yaws, the sample's lowest finite score."""
    vol = _volume("box")
    n_yaw, ns, _ = vol.volume_shape
    torch.manual_seed(0)
    score = vol.mask(torch.randn(1, n_yaw, ns, ns), torch.zeros(1))
    r, mpp = vol.shift_px, MAP.mpp
    k, i, j = 3, r + 5, r - 7  # a candidate inside the square
    f, l, yaw = -(i - r) * mpp, -(j - r) * mpp, float(vol.yaws[k])
    poses = torch.tensor(
        [
            [f, l, yaw],
            [f, l - 0.5 * mpp, yaw],  # halfway to column j + 1
            [f - 0.5 * mpp, l, yaw],  # halfway to row i + 1
            [f, l, yaw + 0.5 * vol.yaw_step],  # halfway to yaw k + 1
            [f, l, float(vol.yaws[-1]) + 2 * vol.yaw_step],  # beyond the searched yaws
            [40.0, 40.0, yaw],  # outside the ±30 m square
        ]
    )[None]
    got = vol.sample(score, poses)[0]
    s = score[0]
    low = s[torch.isfinite(s)].min()
    want = torch.stack(
        [
            s[k, i, j],
            (s[k, i, j] + s[k, i, j + 1]) / 2,
            (s[k, i, j] + s[k, i + 1, j]) / 2,
            (s[k, i, j] + s[k + 1, i, j]) / 2,
            low,
            low,
        ]
    )
    torch.testing.assert_close(got, want, atol=1e-5, rtol=0)
