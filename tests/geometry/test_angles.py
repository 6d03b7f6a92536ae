import math

import numpy as np
import pytest
import torch
from hypothesis import given
from hypothesis import strategies as st

from holo.geometry import angle_diff, wrap_angle


@pytest.mark.parametrize(
    ("angle", "expected"),
    [
        (0.0, 0.0),
        (math.pi, math.pi),
        (-math.pi, math.pi),
        (3 * math.pi, math.pi),
        (-3 * math.pi / 2, math.pi / 2),
        (2 * math.pi + 0.1, 0.1),
        (-0.1, -0.1),
    ],
)
def test_wrap_known_values(angle, expected):
    assert wrap_angle(angle) == pytest.approx(expected, abs=1e-12)
    assert float(wrap_angle(np.array(angle))) == pytest.approx(expected, abs=1e-12)
    assert float(wrap_angle(torch.tensor(angle, dtype=torch.float64))) == pytest.approx(expected, abs=1e-12)


@given(st.floats(-100, 100, allow_nan=False))
def test_wrap_range_and_equivalence(a):
    w = wrap_angle(a)
    assert -math.pi < w <= math.pi
    assert math.cos(w) == pytest.approx(math.cos(a), abs=1e-9)
    assert math.sin(w) == pytest.approx(math.sin(a), abs=1e-9)


def test_angle_diff_across_pi():
    d = angle_diff(math.radians(179.0), math.radians(-179.0))
    assert math.degrees(d) == pytest.approx(-2.0)
