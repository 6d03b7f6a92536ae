import math

import numpy as np

from holo.data.priors import sample_prior, token_rng


def test_token_rng_is_deterministic_and_token_dependent():
    a = sample_prior((10.0, 20.0, 0.5), 30, 30, token_rng("abc"))
    b = sample_prior((10.0, 20.0, 0.5), 30, 30, token_rng("abc"))
    c = sample_prior((10.0, 20.0, 0.5), 30, 30, token_rng("abd"))
    assert a == b and a != c
    assert sample_prior((0, 0, 0), 30, 30, token_rng("abc", seed=1)) != sample_prior(
        (0, 0, 0), 30, 30, token_rng("abc")
    )


def test_prior_noise_is_uniform_within_bounds():
    rng = np.random.default_rng(0)
    gt = (100.0, -50.0, math.pi - 0.1)
    pri = np.array([sample_prior(gt, 40, 30, rng) for _ in range(4000)])
    d = pri[:, :2] - np.array(gt[:2])
    assert np.abs(d).max() <= 40 and np.abs(d).max() > 39
    dyaw = np.degrees(np.angle(np.exp(1j * (pri[:, 2] - gt[2]))))
    assert np.abs(dyaw).max() <= 30 + 1e-9 and np.abs(dyaw).max() > 29
    assert (pri[:, 2] <= math.pi).all() and (pri[:, 2] > -math.pi).all()
    assert abs(np.mean(np.abs(d[:, 0])) - 20) < 1.0  # uniform on [-40, 40]
