import torch

from holo.models.correlation import SiameseEncoder, correlation_pyramid, lookup, window_offsets


def linear_volume(n: int, h: int, w: int, a: float, b: float, c: float) -> torch.Tensor:
    """[n, 1, h, w] volume whose value at pixel centre (u, v) is a*u + b*v + c (bilinear-exact)."""
    v, u = torch.meshgrid(torch.arange(h) + 0.5, torch.arange(w) + 0.5, indexing="ij")
    return (a * u + b * v + c).expand(n, 1, h, w).clone()


def test_lookup_is_exact_on_a_non_square_grid_at_both_levels():
    # Map feature grid 12 x 28 (non-square), BEV grid 3 x 5: a square-only normalisation would fail.
    hm, wm, hb, wb, r = 12, 28, 3, 5, 2
    a, b, c = 0.7, -1.3, 40.0
    level0 = linear_volume(hb * wb, hm, wm, a, b, c)
    pyramid = [level0, torch.nn.functional.avg_pool2d(level0, 2)]
    gen = torch.Generator().manual_seed(1)
    # Keep every sample inside the level-1 grid so no zero padding enters the interpolation.
    lo, hi = 2 * r + 1.5, torch.tensor([wm, hm]) - 2 * r - 1.5
    coords = lo + torch.rand(1, hb, wb, 2, generator=gen) * (hi - lo)
    out = lookup(pyramid, coords, r)
    assert out.shape == (1, 2 * (2 * r + 1) ** 2, hb, wb)
    off = window_offsets(r).reshape(-1, 2)  # [(2r+1)^2, 2] (du, dv)
    for level in range(2):
        pts = coords.reshape(-1, 1, 2) + off * 2**level  # level-l offsets are 2^l level-0 pixels
        expected = a * pts[..., 0] + b * pts[..., 1] + c  # [hb*wb, (2r+1)^2]
        got = out[0, level * off.shape[0] : (level + 1) * off.shape[0]].reshape(off.shape[0], -1).T
        torch.testing.assert_close(got, expected, atol=1e-4, rtol=1e-5)


def test_lookup_is_zero_outside_the_map():
    vol = torch.ones(1, 1, 8, 16)
    out = lookup([vol], torch.tensor([[[[-20.0, -20.0]]]]), 1)
    assert torch.count_nonzero(out) == 0


def test_correlation_is_relu_of_scaled_dot_products():
    f_bev, f_map = torch.randn(2, 8, 3, 4), torch.randn(2, 8, 6, 10)
    pyr = correlation_pyramid(f_bev, f_map, levels=2)
    assert pyr[0].shape == (2 * 12, 1, 6, 10) and pyr[1].shape == (2 * 12, 1, 3, 5)
    assert pyr[0].dtype == torch.float32 and (pyr[0] >= 0).all()
    # BEV cell (row 1, col 2) of sample 1 against map cell (row 4, col 7).
    dot = (f_bev[1, :, 1, 2] * f_map[1, :, 4, 7]).sum() / 8**0.5
    torch.testing.assert_close(pyr[0][1 * 12 + 1 * 4 + 2, 0, 4, 7], dot.clamp(min=0))


def test_siamese_encoder_downsamples_by_four_with_shared_weights():
    enc = SiameseEncoder(6, 16, width=8)
    x = torch.randn(1, 6, 32, 48)
    assert enc(x).shape == (1, 16, 8, 12)
    assert enc(torch.randn(1, 6, 64, 64)).shape == (1, 16, 16, 16)
