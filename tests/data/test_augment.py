import numpy as np
import pytest

from holo.data.augment import AugmentConfig, post_transform, sample_transform, warp_image


def _dot_image(h, w, u, v):
    img = np.zeros((h, w, 3), np.uint8)
    img[v - 2 : v + 3, u - 2 : u + 3] = 255
    return img


def test_eval_transform_known_values():
    # 1600x900 -> 128x352: resize 0.22 (width), crop the bottom-centred band at 11 % from the bottom.
    a = sample_transform((900, 1600), (128, 352), AugmentConfig(), None)
    assert a[0, 0] == pytest.approx(0.22) and a[1, 1] == pytest.approx(0.22)
    assert a[0, 2] == pytest.approx(0.0)
    assert a[1, 2] == pytest.approx(-((1 - 0.11) * 198 - 128))


@pytest.mark.parametrize("seed", range(6))
def test_post_transform_matches_the_warped_image(seed):
    rng = np.random.default_rng(seed)
    h, w, out = 450, 800, (128, 352)
    a = sample_transform((h, w), out, AugmentConfig(), rng)
    rot, trans = post_transform(a)
    # A point that stays inside the crop.
    for _ in range(20):
        u, v = rng.integers(50, w - 50), rng.integers(50, h - 50)
        p = rot @ np.array([u + 0.5, v + 0.5, 1.0]) + trans
        if 8 < p[0] < out[1] - 8 and 8 < p[1] < out[0] - 8:
            break
    else:
        pytest.skip("no interior point")
    warped = warp_image(_dot_image(h, w, u, v), a, out)[..., 0].astype(float)
    vv, uu = np.nonzero(warped > 0)
    wts = warped[vv, uu]
    centroid = np.array([(uu + 0.5) @ wts, (vv + 0.5) @ wts]) / wts.sum()
    np.testing.assert_allclose(centroid, p[:2], atol=0.35)


def test_training_transforms_vary_and_stay_in_limits():
    rng = np.random.default_rng(0)
    scales = []
    for _ in range(50):
        a = sample_transform((900, 1600), (128, 352), AugmentConfig(), rng)
        scales.append(np.sqrt(abs(np.linalg.det(a[:, :2]))))
    scales = np.array(scales)
    assert scales.min() >= 0.22 * 0.877 - 1e-9 and scales.max() <= 0.22 * 1.023 + 1e-9
    assert scales.std() > 0
