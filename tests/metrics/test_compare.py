import numpy as np
import pytest

from holo.errors import InputError
from holo.metrics import paired_difference, scene_bootstrap


def samples(tokens, scenes, pos):
    return {
        "token": list(tokens),
        "scene": list(scenes),
        "position_m": list(pos),
        "orientation_deg": list(pos),
    }


def test_bootstrap_resamples_scenes_not_samples():
    # Two scenes of 50 identical samples each, means 0 and 10: the scene mean is all that varies, so the
    # interval spans (nearly) 0 .. 10; a keyframe bootstrap would give a tight interval around 5.
    values = np.r_[np.zeros(50), np.full(50, 10.0)]
    scenes = ["a"] * 50 + ["b"] * 50
    lo, hi = scene_bootstrap(values, scenes)
    assert lo == pytest.approx(0.0) and hi == pytest.approx(10.0)
    lo, hi = scene_bootstrap(np.full(30, 2.5), ["s"] * 10 + ["t"] * 20)
    assert lo == hi == pytest.approx(2.5)
    rng = np.random.default_rng(1)
    many = rng.normal(3.0, 1.0, 400)
    lo, hi = scene_bootstrap(many, [f"s{i // 4}" for i in range(400)])
    assert lo < many.mean() < hi and hi - lo < 0.5
    with pytest.raises(InputError, match="scene labels"):
        scene_bootstrap(np.zeros(3), ["a", "b"])


def test_paired_difference_matches_samples_by_token():
    a = samples(["t1", "t2", "t3", "t4"], ["s1", "s1", "s2", "s2"], [1.0, 2.0, 3.0, 4.0])
    b = samples(["t4", "t3", "t2", "t9"], ["s2", "s2", "s1", "s3"], [5.0, 4.0, 3.0, 0.0])  # t1, t9 unmatched
    d = paired_difference(a, b)
    assert d["n"] == 3 and d["scenes"] == 2 and d["mean"] == pytest.approx(-1.0)
    assert d["lo"] == pytest.approx(-1.0) and d["hi"] == pytest.approx(-1.0)
    assert paired_difference(a, a)["mean"] == 0.0
    with pytest.raises(InputError, match="share no sample"):
        paired_difference(a, samples(["x"], ["s"], [1.0]))
