"""The local-search readout: on a correlation volume that peaks where the true pose projects each BEV
cell, its iterations find that pose from a prior tens of metres and degrees away."""

import math

import pytest
import torch

from holo.geometry import SE2, GridSpec, apply_homography, relative_pose_to_homography
from holo.models.estimator import CorrelationEstimator
from holo.models.local_search import LocalSearchReadout
from holo.models.losses import readout_nll
from holo.models.pose_state import prior_state

BEV = GridSpec.from_extent(64.0, 64.0, 0.5)
MAP = GridSpec.from_extent(128.0, 128.0, 1.0)
TRUE = torch.tensor([[12.0, -17.0, math.radians(21.0)], [-25.0, 8.5, math.radians(-14.0)], [3.3, 26.0, 0.05]])


def oracle_pyramid(readout: LocalSearchReadout, pose: torch.Tensor, levels: int = 2) -> list[torch.Tensor]:
    """[B*n, 1, h, w] correlation of each BEV cell: a bump of 1.5 feature cells at the pixel the true
    pose projects the cell centre to, and its 2x average-pooled levels."""
    h = relative_pose_to_homography(SE2(pose), BEV, MAP)
    f = readout.map_feat
    x = apply_homography(h, readout.centres.expand(pose.shape[0], -1, -1)) * (f.width / MAP.width)
    grid = f.pixel_centers().reshape(1, 1, -1, 2)
    d2 = (grid - x[:, :, None, :]).square().sum(-1)
    corr = torch.exp(-d2 / (2 * 1.5**2)).reshape(-1, 1, f.height, f.width)
    pyr = [corr]
    for _ in range(levels - 1):
        pyr.append(torch.nn.functional.avg_pool2d(pyr[-1], 2))
    return pyr


def make_readout() -> LocalSearchReadout:
    return LocalSearchReadout(BEV, MAP, BEV.scaled(4), MAP.scaled(4), 8, 4, 2, 30.0, 9, 0.5, 0.0625)


def test_iterations_find_the_true_pose_from_a_distant_prior():
    ro = make_readout()
    with torch.no_grad():
        ro.log_temperature.fill_(math.log(200.0))
    pyr = oracle_pyramid(ro, TRUE)
    weights = torch.full((3, ro.centres.shape[0]), 1.0 / ro.centres.shape[0])
    pose = torch.zeros(3, 3)
    errors = []
    for i in range(6):
        _, step = ro(pyr, weights, pose, i)
        best = step.poses.gather(1, step.logits.argmax(1)[:, None, None].expand(-1, 1, 3))[:, 0]
        pose, mass = ro._mode_mean(step.logits, step.poses, step.spacing)
        assert ((mass > 0) & (mass <= 1 + 1e-6)).all()
        errors.append((pose[:, :2] - TRUE[:, :2]).norm(dim=-1))
        assert best.shape == (3, 3)
    assert (errors[0] < 8.0).all()  # the first, coarse iteration lands within two of its steps
    assert (errors[-1] < 0.5).all(), errors
    yaw_err = (pose[:, 2] - TRUE[:, 2]).abs()
    assert (yaw_err < math.radians(1.0)).all(), yaw_err


def test_the_returned_corners_encode_the_new_pose():
    ro = make_readout()
    pyr = oracle_pyramid(ro, TRUE)
    weights = torch.full((3, ro.centres.shape[0]), 1.0 / ro.centres.shape[0])
    corners, step = ro(pyr, weights, torch.zeros(3, 3), 0)
    pose, _ = ro._mode_mean(step.logits, step.poses, step.spacing)
    h = relative_pose_to_homography(SE2(pose), BEV, MAP)
    torch.testing.assert_close(corners, apply_homography(h, BEV.corners_px().expand(3, 4, 2)))


def test_window_candidates_move_the_pose_by_the_offsets_in_metres():
    """A map feature cell is 4 m: the candidates of level 0 lie on a 4 m lattice around the pose,
    those of level 1 on an 8 m one, each at every searched yaw."""
    ro = make_readout()
    pyr = oracle_pyramid(ro, TRUE)
    weights = torch.full((3, ro.centres.shape[0]), 1.0 / ro.centres.shape[0])
    _, step = ro(pyr, weights, torch.zeros(3, 3), 0)
    per_yaw = step.poses.view(3, 9, 2, 81, 3)
    torch.testing.assert_close(per_yaw[0, 4, 0, :, :2].abs().amax(0), torch.tensor([16.0, 16.0]))
    torch.testing.assert_close(per_yaw[0, 4, 1, :, :2].abs().amax(0), torch.tensor([32.0, 32.0]))
    torch.testing.assert_close(per_yaw[0, :, 0, 40, 2], torch.linspace(-1, 1, 9) * math.radians(30.0))
    # The next iteration's window is half as large.
    _, step1 = ro(pyr, weights, torch.zeros(3, 3), 1)
    torch.testing.assert_close(
        step1.poses.view(3, 9, 2, 81, 3)[0, 4, 0, :, :2].abs().amax(0), torch.tensor([8.0, 8.0])
    )


def test_readout_nll_is_low_when_the_candidates_near_the_truth_win():
    ro = make_readout()
    pyr = oracle_pyramid(ro, TRUE)
    weights = torch.full((3, ro.centres.shape[0]), 1.0 / ro.centres.shape[0])
    _, step = ro(pyr, weights, torch.zeros(3, 3), 0)
    uniform = math.log(step.logits.shape[1])
    right = readout_nll(step.logits, step.poses, step.spacing, TRUE)
    wrong = readout_nll(-step.logits, step.poses, step.spacing, TRUE)
    assert right < uniform - 1 and wrong > uniform + 1, (right, uniform, wrong)
    # Out of reach of every candidate: nothing to learn.
    far = TRUE + torch.tensor([200.0, 0.0, 0.0])
    assert readout_nll(step.logits, step.poses, step.spacing, far) == 0


def test_estimator_refines_from_a_coarse_estimate_with_the_finest_iterations():
    est = CorrelationEstimator(
        BEV, MAP, feature_dim=8, corr_dim=8, encoder_width=8, iterations=6, decoder_width=8, readout="search"
    )
    phi = torch.randn(2, 8, 128, 128)
    out = est(phi, torch.randn(2, 8, 128, 128), init_pose=TRUE[:2], iterations=2)
    assert len(out["pose_tile"]) == 2 and len(out["readout_logits"]) == 2
    span = out["readout_poses"][0].view(2, 9, 2, 81, 3)[0, :, 0, 40, 2] - TRUE[0, 2]
    # Iteration 5 of 6 (scale 1/16): +-30 deg / 16.
    torch.testing.assert_close(span.abs().amax(), torch.tensor(math.radians(30.0) / 16), atol=1e-5, rtol=0)
    state = prior_state(BEV, MAP, 2, torch.device("cpu"))
    assert state.pose.shape == out["pose_tile"][-1].shape


def test_search_readout_refuses_a_pose_head_and_an_even_yaw_count():
    with pytest.raises(ValueError, match="head 'homography'"):
        CorrelationEstimator(BEV, MAP, 8, corr_dim=8, encoder_width=8, head="pose", readout="search")
    with pytest.raises(ValueError, match="odd"):
        LocalSearchReadout(BEV, MAP, BEV.scaled(4), MAP.scaled(4), 8, 4, 2, 30.0, 8, 0.5, 0.1)
    with pytest.raises(ValueError, match="readout"):
        CorrelationEstimator(BEV, MAP, 8, corr_dim=8, encoder_width=8, readout="argmax")


def test_the_winning_modes_mass_is_high_on_a_clear_peak_and_low_on_a_flat_volume():
    ro = make_readout()
    with torch.no_grad():
        ro.log_temperature.fill_(math.log(200.0))
    weights = torch.full((3, ro.centres.shape[0]), 1.0 / ro.centres.shape[0])
    _, peaked = ro(oracle_pyramid(ro, TRUE), weights, torch.zeros(3, 3), 0)
    flat = [torch.ones_like(c) for c in oracle_pyramid(ro, TRUE)]
    _, uniform = ro(flat, weights, torch.zeros(3, 3), 0)
    assert (peaked.mode_mass > 0.5).all() and (uniform.mode_mass < 0.05).all(), (
        peaked.mode_mass,
        uniform.mode_mass,
    )
    est = CorrelationEstimator(
        BEV, MAP, feature_dim=8, corr_dim=8, encoder_width=8, iterations=2, decoder_width=8, readout="search"
    )
    out = est(torch.randn(2, 8, 128, 128), torch.randn(2, 8, 128, 128))
    assert out["confidence"].shape == (2,) and ((out["confidence"] > 0) & (out["confidence"] <= 1)).all()
