"""Sequential localization (holo.inference.sequence): candidates carried between keyframes by odometry."""

from __future__ import annotations

import math

import pytest
import torch
from hypothesis import given, settings
from hypothesis import strategies as st

from holo.errors import InputError
from holo.geometry import SE2, GridSpec
from holo.inference.sequence import SequenceFusion, _Past
from holo.models.pose_volume import PoseVolume

BEV, MAP = GridSpec(32, 32, 1.0), GridSpec(64, 64, 1.0)


def _volume() -> PoseVolume:
    return PoseVolume(BEV, MAP, noise_m=10.0, noise_deg=10.0, yaw_step_deg=2.0)


def _expected_cells(vol: PoseVolume, prior_t, gt_t, prior_s, gt_s, k: int, i: int, j: int) -> torch.Tensor:
    """(yaw step, row, column) in the volume of s of candidate (k, i, j) of t, through SE2 alone."""
    r, mpp = vol.shift_px, MAP.mpp
    cand = SE2(torch.tensor([-(i - r) * mpp, -(j - r) * mpp, float(vol.yaws[k])], dtype=torch.float64))
    world_t = SE2(prior_t).compose(cand)
    world_s = world_t.compose(SE2(gt_s).relative_to(SE2(gt_t)))  # the same motion as the truth's
    rel = world_s.relative_to(SE2(prior_s)).data
    dyaw = math.atan2(math.sin(rel[2] - vol.yaws[0]), math.cos(rel[2] - vol.yaws[0]))
    return torch.tensor([dyaw / vol.yaw_step, r - rel[0] / mpp, r - rel[1] / mpp])


pose = st.tuples(st.floats(-500, 500), st.floats(-500, 500), st.floats(-math.pi, math.pi)).map(
    lambda p: torch.tensor(p, dtype=torch.float64)
)
offset = st.tuples(st.floats(-10, 10), st.floats(-10, 10), st.floats(-0.17, 0.17)).map(
    lambda p: torch.tensor(p, dtype=torch.float64)
)


@settings(max_examples=40, deadline=None)
@given(
    gt_t=pose,
    step=st.tuples(st.floats(-12, 12), st.floats(-3, 3), st.floats(-0.3, 0.3)),
    off_t=offset,
    off_s=offset,
    frame=pose,
    cell=st.tuples(st.integers(0, 10), st.integers(0, 2 * 11), st.integers(0, 2 * 11)),
)
def test_candidates_reach_the_same_world_pose_in_the_past_keyframe(gt_t, step, off_t, off_s, frame, cell):
    """Any candidate of keyframe t, carried back by the truth's motion, lands where SE2 puts it in the
    volume of s, whatever the priors and the odometry's own frame (odometry = frame ∘ truth)."""
    vol = _volume()
    fusion = SequenceFusion(vol, 1, 30.0, -20.0)
    gt_s = SE2(gt_t).compose(SE2(torch.tensor(step, dtype=torch.float64))).data
    prior_t, prior_s = gt_t + off_t, gt_s + off_s
    odo = lambda g: SE2(frame).compose(SE2(g)).data  # noqa: E731
    past = _Past(torch.zeros(vol.volume_shape), prior_s, odo(gt_s))
    cells = fusion.source_cells(prior_t, odo(gt_t), past)
    k, i, j = cell
    want = _expected_cells(vol, prior_t, gt_t, prior_s, gt_s, k, i, j)
    assert torch.allclose(cells[k, i, j].double(), want, atol=1e-3)


def test_same_prior_and_no_motion_read_every_candidate_in_place():
    vol = _volume()
    fusion = SequenceFusion(vol, 1, 30.0, -20.0)
    p = torch.tensor([10.0, -4.0, 0.3], dtype=torch.float64)
    cells = fusion.source_cells(p, p, _Past(torch.zeros(vol.volume_shape), p, p))
    n_yaw, ns, _ = vol.volume_shape
    idx = torch.stack(
        torch.meshgrid(torch.arange(n_yaw), torch.arange(ns), torch.arange(ns), indexing="ij"), -1
    ).float()
    assert torch.allclose(cells, idx, atol=1e-4)
    log_post = torch.rand(vol.volume_shape)
    assert torch.allclose(fusion._read(cells, log_post), log_post, atol=1e-4)


def _bump_scores(
    vol: PoseVolume, prior: torch.Tensor, peaks: list[tuple[torch.Tensor, float]]
) -> torch.Tensor:
    """Scores with a peak of the given height at each world pose (quadratic fall-off in cells)."""
    n_yaw, ns, _ = vol.volume_shape
    kk, ii, jj = torch.meshgrid(torch.arange(n_yaw), torch.arange(ns), torch.arange(ns), indexing="ij")
    score = torch.full(vol.volume_shape, -200.0)
    for world, height in peaks:
        rel = SE2(world).relative_to(SE2(prior)).data[None]
        idx, inside = vol.cell_of(rel.float())
        assert inside.all()
        k, rem = divmod(int(idx), ns * ns)
        i, j = divmod(rem, ns)
        d2 = (ii - i) ** 2 + (jj - j) ** 2 + (kk - k) ** 2
        score = torch.maximum(score, height - 20.0 * d2)
    return vol.mask(score[None], prior[2:3])[0]


def _step(fusion: SequenceFusion, scene: str, score, prior, odometry) -> torch.Tensor:
    """One keyframe of an online fusion (``future=0``) -> its fused relative pose [3]."""
    (ready,) = fusion.push(None, scene, score, prior, odometry)
    return fusion.estimates([ready])[1][0]


def test_past_keyframes_resolve_an_along_road_ambiguity():
    """Each keyframe sees the truth and a decoy 7 m further along the road, at a new place each time;
    the last keyframe prefers its decoy. Alone it is 7 m off; with its past it finds the truth."""
    vol = _volume()
    fusion = SequenceFusion(vol, 3, 30.0, -20.0)
    errors = []
    for t in range(4):
        gt = torch.tensor([5.0 * t, 0.0, 0.0], dtype=torch.float64)  # east along a road, 5 m a keyframe
        prior = gt + torch.tensor([3.0 - 2 * t, 2.0, 0.05 * (t - 1)], dtype=torch.float64)
        decoy = gt + torch.tensor([7.0 if t % 2 else -7.0, 0.0, 0.0], dtype=torch.float64)
        score = _bump_scores(vol, prior, [(gt, 100.0), (decoy, 160.0 if t == 3 else 40.0)])
        alone, _, _ = vol.refine(score[None])
        fused = _step(fusion, "drive", score, prior, gt)
        world = lambda rel: SE2(prior).compose(SE2(rel.double())).data  # noqa: E731,B023
        errors.append((torch.dist(world(alone[0])[:2], gt[:2]), torch.dist(world(fused)[:2], gt[:2])))
    alone_err, fused_err = errors[-1]
    assert alone_err > 6.0
    assert fused_err < 1.0


def test_first_keyframe_and_zero_frames_are_the_search_itself():
    vol = _volume()
    torch.manual_seed(0)
    scores = [vol.mask(torch.randn(1, *vol.volume_shape) * 30, torch.tensor([0.1]))[0] for _ in range(3)]
    p = torch.tensor([0.0, 0.0, 0.1], dtype=torch.float64)
    alone = [vol.refine(s[None])[0][0] for s in scores]
    single = SequenceFusion(vol, 0, 30.0, -20.0)
    assert all(torch.allclose(_step(single, "a", s, p, p), a) for s, a in zip(scores, alone, strict=True))
    fusion = SequenceFusion(vol, 2, 30.0, -20.0)
    assert torch.allclose(_step(fusion, "a", scores[0], p, p), alone[0])
    assert not torch.allclose(_step(fusion, "a", scores[1], p, p), alone[1])
    assert torch.allclose(_step(fusion, "b", scores[2], p, p), alone[2])  # a new drive forgets "a"


def test_bad_settings_and_shapes_are_refused():
    vol = _volume()
    for frames, temperature, floor, field in [
        (-1, 30, -20, "frames"),
        (2, 0, -20, "temperature"),
        (2, 30, 0, "floor"),
    ]:
        with pytest.raises(InputError, match=rf"sequence\.{field}"):
            SequenceFusion(vol, frames, temperature, floor)
    p = torch.zeros(3, dtype=torch.float64)
    with pytest.raises(InputError, match="score volume of shape"):
        SequenceFusion(vol, 2, 30.0, -20.0).push(0, "a", torch.zeros(3, 4, 5), p, p)
    with pytest.raises(InputError, match="no fused keyframe"):
        SequenceFusion(vol, 2, 30.0, -20.0, future=1).estimates([])


def _drive(vol: PoseVolume, n: int = 5, seed: int = 0):
    """n keyframes driving east with a turn: random scores, priors off the truth, the truth as odometry."""
    g = torch.Generator().manual_seed(seed)
    gts = [torch.tensor([4.0 * t, 0.5 * t * t, 0.08 * t], dtype=torch.float64) for t in range(n)]
    priors = [
        gt + (torch.rand(3, generator=g, dtype=torch.float64) - 0.5) * torch.tensor([8, 8, 0.2]) for gt in gts
    ]
    scores = [
        vol.mask(torch.randn(1, *vol.volume_shape, generator=g) * 30, p[2:3].float())[0] for p in priors
    ]
    return scores, priors, gts


def _smoothed(vol: PoseVolume, frames: int, future: int, scores, priors, gts, scene: str = "a"):
    fusion = SequenceFusion(vol, frames, 30.0, -20.0, future=future)
    out = []
    for t, (s, p, g) in enumerate(zip(scores, priors, gts, strict=True)):
        out += fusion.push(t, scene, s, p, g)
    return dict(out + fusion.flush())


def test_the_next_keyframes_count_as_the_past_of_the_reversed_drive():
    """Smoothing is symmetric in time: keyframe t with its F next keyframes is keyframe t of the drive
    driven backwards with its F previous ones, and past and future terms add."""
    vol = _volume()
    scores, priors, gts = _drive(vol)
    future = _smoothed(vol, 0, 2, scores, priors, gts)
    backwards = SequenceFusion(vol, 2, 30.0, -20.0)
    n = len(scores)
    for t in reversed(range(n)):
        assert torch.allclose(
            backwards.push(t, "a", scores[t], priors[t], gts[t])[0][1], future[t], atol=1e-4
        )
    past, both = _smoothed(vol, 2, 0, scores, priors, gts), _smoothed(vol, 2, 2, scores, priors, gts)
    own = _smoothed(vol, 0, 0, scores, priors, gts)
    for t in range(n):
        finite = torch.isfinite(own[t])
        want = (past[t] + future[t] - own[t])[finite]
        assert torch.allclose(both[t][finite], want, atol=1e-3)
        assert not torch.isfinite(both[t][~finite]).any()
    assert not torch.allclose(future[0], own[0]) and torch.allclose(future[n - 1], own[n - 1])


def test_push_returns_each_keyframe_once_in_order_when_its_future_has_come():
    vol = _volume()
    scores, priors, gts = _drive(vol, 4)
    fusion = SequenceFusion(vol, 1, 30.0, -20.0, future=2)
    got = [
        [k for k, _ in fusion.push(("a", t), "a", s, p, g)]
        for t, (s, p, g) in enumerate(zip(scores, priors, gts, strict=True))
    ]
    assert got == [[], [], [("a", 0)], [("a", 1)]]
    # A new drive first completes the old one's pending keyframes with the future they had.
    first = fusion.push(("b", 0), "b", scores[0], priors[0], gts[0])
    assert [k for k, _ in first] == [("a", 2), ("a", 3)]
    assert [k for k, _ in fusion.flush()] == [("b", 0)] and fusion.flush() == []
    alone = _smoothed(vol, 0, 0, scores, priors, gts)
    assert torch.allclose(first[1][1], _smoothed(vol, 1, 2, scores, priors, gts)[3])
    assert not torch.allclose(first[1][1], alone[3])  # its past keyframe counted


def test_the_first_keyframe_is_resolved_by_the_next_ones():
    """As the along-road test, backwards in time: the first keyframe prefers its decoy; its next three
    keyframes find the truth."""
    vol = _volume()
    scores, priors, gts = [], [], []
    for t in range(4):
        gt = torch.tensor([5.0 * t, 0.0, 0.0], dtype=torch.float64)
        prior = gt + torch.tensor([3.0 - 2 * t, 2.0, 0.05 * (t - 1)], dtype=torch.float64)
        decoy = gt + torch.tensor([7.0 if t % 2 else -7.0, 0.0, 0.0], dtype=torch.float64)
        scores.append(_bump_scores(vol, prior, [(gt, 100.0), (decoy, 160.0 if t == 0 else 40.0)]))
        priors.append(prior)
        gts.append(gt)
    for future, worst, best in ((0, 6.0, math.inf), (3, -math.inf, 1.0)):
        fused = _smoothed(vol, 0, future, scores, priors, gts)[0]
        rel = vol.refine(fused[None])[0][0].double()
        err = torch.dist(SE2(priors[0]).compose(SE2(rel)).data[:2], gts[0][:2])
        assert worst < err < best


def test_a_negative_future_is_refused():
    with pytest.raises(InputError, match=r"sequence\.future must be >= 0"):
        SequenceFusion(_volume(), 2, 30.0, -20.0, future=-1)


def test_correlated_evidence_widens_the_fused_spread_and_keeps_the_estimate():
    """A car standing still sees the same street four times: evidence worth one keyframe. Counted as
    independent it narrows the spread by about 2 (sqrt 4); with correlation near 1 the spread is the
    one keyframe's. The estimate is the same either way."""
    vol = _volume()
    p = torch.tensor([0.0, 0.0, 0.1], dtype=torch.float64)
    truth = p + torch.tensor([2.0, -1.0, 0.0], dtype=torch.float64)
    # A Gaussian posterior of a few cells' spread, nowhere near the floor.
    idx, _ = vol.cell_of(SE2(truth).relative_to(SE2(p)).data[None].float())
    n_yaw, ns, _ = vol.volume_shape
    k, (i, j) = int(idx) // (ns * ns), divmod(int(idx) % (ns * ns), ns)
    kk, ii, jj = torch.meshgrid(torch.arange(n_yaw), torch.arange(ns), torch.arange(ns), indexing="ij")
    score = vol.mask((-300.0 * ((ii - i) ** 2 + (jj - j) ** 2 + (kk - k) ** 2) / 18.0)[None].float(), p[2:3])[
        0
    ]
    spreads, poses = {}, {}
    for rho in (0.0, 0.999):
        fusion = SequenceFusion(vol, 3, 300.0, -20.0, correlation=rho)
        for _ in range(4):
            (ready,) = fusion.push(None, "still", score, p, p)
        _, pose, _, spread = fusion.estimates([ready])
        spreads[rho], poses[rho] = spread[0], pose[0]
    alone = SequenceFusion(vol, 0, 300.0, -20.0)
    (ready,) = alone.push(None, "still", score, p, p)
    single = alone.estimates([ready])[3][0]
    assert torch.allclose(poses[0.0], poses[0.999], atol=1e-4)
    assert torch.allclose(spreads[0.999], single, rtol=0.01)
    ratio = spreads[0.0] / single
    assert (ratio > 0.4).all() and (ratio < 0.65).all()
    with pytest.raises(InputError, match=r"sequence.correlation must be in \[0, 1\)"):
        SequenceFusion(vol, 3, 300.0, -20.0, correlation=1.0)
