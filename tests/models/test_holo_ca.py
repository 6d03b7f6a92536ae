import pytest
import torch

from holo.geometry import SE2, GridSpec, apply_homography, relative_pose_to_homography
from holo.models.holo_ca import CrossAttentionEstimator, metric_position_encoding, warp_bev

BEV = GridSpec.from_extent(16.0, 24.0, 0.5)  # 32 x 48 px
MAP = GridSpec.from_extent(32.0, 32.0, 1.0)


def test_warp_samples_the_features_at_the_mapped_pixel_centres():
    v, u = torch.meshgrid(torch.arange(BEV.height) + 0.5, torch.arange(BEV.width) + 0.5, indexing="ij")
    phi = torch.stack([u, v])[None].clone()  # features = own pixel coordinates (bilinear-exact)
    torch.testing.assert_close(warp_bev(phi, torch.eye(3)[None], BEV), phi)
    h0 = relative_pose_to_homography(SE2.identity(1), BEV, MAP).float()
    hk = relative_pose_to_homography(SE2(torch.tensor([[0.6, -0.4, 0.05]])), BEV, MAP).float()
    g = torch.linalg.inv(hk) @ h0
    out = warp_bev(phi, g, BEV)
    q = apply_homography(g, BEV.pixel_centers().reshape(1, -1, 2)).reshape(BEV.height, BEV.width, 2)
    inside = (q[..., 0] > 1) & (q[..., 0] < BEV.width - 1) & (q[..., 1] > 1) & (q[..., 1] < BEV.height - 1)
    torch.testing.assert_close(out[0, 0][inside], q[..., 0][inside], atol=1e-4, rtol=0)
    torch.testing.assert_close(out[0, 1][inside], q[..., 1][inside], atol=1e-4, rtol=0)


def test_position_encoding_is_metric_and_bounded():
    enc = metric_position_encoding(BEV.scaled(4), 16, 32.0)
    assert enc.shape == (BEV.height // 4 * BEV.width // 4, 16) and enc.abs().max() <= 1
    with pytest.raises(ValueError, match="divisible by 4"):
        metric_position_encoding(BEV, 10, 32.0)


class FixedOutput(torch.nn.Module):
    def __init__(self, out: torch.Tensor) -> None:
        super().__init__()
        self.out = out

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return self.out


def test_iterations_need_warping_and_compose_onto_the_previous_estimate():
    with pytest.raises(ValueError, match="warp"):
        CrossAttentionEstimator(BEV, MAP, 8, embed_dim=8, token_dim=8, layers=1, warp=False, iterations=2)
    est = CrossAttentionEstimator(BEV, MAP, 8, embed_dim=8, token_dim=8, layers=1, heads=2, iterations=2)
    # A head that always predicts the same displacement D from the prior: H1 = DLT(c0 + D), and the
    # second iteration, seeing Phi_bev re-warped by H1, must compose to H2 = H1 H0^-1 H1.
    disp = torch.tensor([[[1.0, 0.5], [0.5, -0.5], [-0.25, 0.0], [0.75, 0.25]]]).expand(2, 4, 2)
    est.head.decoder = FixedOutput(disp.transpose(1, 2).reshape(2, 2, 2, 2))
    out = est(torch.randn(2, 8, BEV.height, BEV.width), torch.randn(2, 8, MAP.height, MAP.width))
    h0 = relative_pose_to_homography(SE2.identity(2), BEV, MAP).float()
    h1, h2 = out["homography"]
    assert not torch.allclose(h1, h0)
    expected = h1 @ torch.linalg.inv(h0) @ h1
    torch.testing.assert_close(h2 / h2[:, 2:, 2:], expected / expected[:, 2:, 2:], atol=1e-4, rtol=1e-4)
    assert all(v.all() for v in out["valid"])
