import math

import torch

from holo.geometry import SE2, GridSpec, homography_to_corners, relative_pose_to_homography
from holo.models.estimator import CorrelationEstimator
from holo.models.homography_head import HomographyHead
from holo.models.pose_state import prior_state

# Cross-resolution, non-square grids: BEV 32 x 48 m at 0.5 m/px, map 96 x 64 m at 1 m/px.
BEV = GridSpec.from_extent(32.0, 48.0, 0.5)
MAP = GridSpec.from_extent(96.0, 64.0, 1.0)
POSES = torch.tensor([[3.0, -4.0, 0.3], [-7.5, 2.0, -0.5], [0.0, 0.0, math.pi / 2 - 0.1]])


def test_projection_matches_the_metric_transform_of_the_feature_cells():
    est = CorrelationEstimator(
        BEV, MAP, feature_dim=8, corr_dim=8, encoder_width=8, iterations=1, decoder_width=8
    )
    h = relative_pose_to_homography(SE2(POSES.double()), BEV, MAP).float()
    x = est.project(h)  # on the map feature grid
    bev_f, map_f = BEV.scaled(4), MAP.scaled(4)
    fl = bev_f.pixel_to_metric(bev_f.pixel_centers())  # [h, w, 2] metres in the ego frame
    expected = map_f.metric_to_pixel(SE2(POSES).apply(fl.reshape(1, -1, 2))).reshape(x.shape)
    torch.testing.assert_close(x, expected, atol=1e-3, rtol=0)


class FixedOutput(torch.nn.Module):
    """Stands in for the decoder: returns a given [B, 2, 2, 2] tensor."""

    def __init__(self, out: torch.Tensor) -> None:
        super().__init__()
        self.out = out

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return self.out


def test_head_recovers_the_exact_pose_from_ground_truth_corner_displacement():
    """BEV = exact warp of the map: the GT corners, laid out as the decoder's 2x2 output, give the GT pose."""
    unit = MAP.width / MAP.scaled(4).width
    head = HomographyHead(4, 8, (16, 24), BEV, MAP, unit)
    state = prior_state(BEV, MAP, len(POSES), torch.device("cpu"))
    h_gt = relative_pose_to_homography(SE2(POSES.double()), BEV, MAP).float()
    gt_corners = homography_to_corners(h_gt, BEV.corners_px())
    disp = (gt_corners - state.corners) / unit  # [B, 4, 2] in decoder units (map-feature px)
    head.decoder = FixedOutput(disp.transpose(1, 2).reshape(-1, 2, 2, 2))  # cells TL TR / BL BR
    new = head(torch.zeros(len(POSES), 4, 16, 24), state)
    assert new.valid.all()
    torch.testing.assert_close(new.corners, gt_corners)
    torch.testing.assert_close(new.pose[:, :2], POSES[:, :2], atol=2e-3, rtol=0)
    torch.testing.assert_close(new.pose[:, 2], POSES[:, 2], atol=1e-4, rtol=0)
    torch.testing.assert_close(new.h / new.h[:, 2:, 2:], h_gt / h_gt[:, 2:, 2:], atol=1e-3, rtol=1e-4)


def test_head_keeps_the_previous_estimate_when_the_dlt_is_degenerate():
    head = HomographyHead(4, 8, (16, 24), BEV, MAP, 4.0)
    state = prior_state(BEV, MAP, 1, torch.device("cpu"))
    collapse = -(state.corners - state.corners.mean(1, keepdim=True)) / 4.0  # all corners onto one point
    head.decoder = FixedOutput(collapse.transpose(1, 2).reshape(1, 2, 2, 2))
    new = head(torch.zeros(1, 4, 16, 24), state)
    assert not new.valid.any()
    torch.testing.assert_close(new.h, state.h)
    assert torch.isfinite(new.pose).all()


def test_estimator_starts_at_the_prior_and_outputs_one_estimate_per_iteration():
    est = CorrelationEstimator(
        BEV, MAP, feature_dim=8, corr_dim=8, encoder_width=8, iterations=3, decoder_width=8
    )
    out = est(torch.randn(2, 8, BEV.height, BEV.width), torch.randn(2, 8, MAP.height, MAP.width))
    assert [p.shape for p in out["pose_tile"]] == [(2, 3)] * 3
    assert [h.shape for h in out["homography"]] == [(2, 3, 3)] * 3
    assert [c.shape for c in out["corners"]] == [(2, 4, 2)] * 3
    assert [v.shape for v in out["valid"]] == [(2,)] * 3
