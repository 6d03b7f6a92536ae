import math

import pytest
import torch
from hypothesis import given, settings
from hypothesis import strategies as st

from holo.geometry import SE2

pose_st = st.tuples(st.floats(-500, 500), st.floats(-500, 500), st.floats(-10, 10))


def test_known_values():
    p = SE2([1.0, 2.0, math.pi / 2])
    pts = torch.tensor([[1.0, 0.0], [0.0, 1.0]])
    torch.testing.assert_close(p.apply(pts), torch.tensor([[1.0, 3.0], [0.0, 2.0]]), atol=1e-6, rtol=0)


def test_yaw_is_wrapped():
    assert SE2([0.0, 0.0, 3 * math.pi]).yaw.item() == pytest.approx(math.pi, abs=1e-6)


@settings(max_examples=50, deadline=None)
@given(pose_st, pose_st)
def test_compose_inverse_and_relative(a, b):
    pa, pb = SE2(torch.tensor(a, dtype=torch.float64)), SE2(torch.tensor(b, dtype=torch.float64))
    ident = pa.compose(pa.inverse())
    torch.testing.assert_close(ident.data, torch.zeros(3, dtype=torch.float64), atol=1e-9, rtol=0)
    rel = pb.relative_to(pa)
    torch.testing.assert_close(pa.compose(rel).data, pb.data, atol=1e-9, rtol=0)
    torch.testing.assert_close((pa @ pb).matrix(), pa.matrix() @ pb.matrix(), atol=1e-9, rtol=0)
    pts = torch.randn(5, 2, dtype=torch.float64)
    torch.testing.assert_close(pa.apply(pb.apply(pts)), (pa @ pb).apply(pts), atol=1e-9, rtol=0)
    torch.testing.assert_close(SE2.from_matrix(pa.matrix()).data, pa.data, atol=1e-9, rtol=0)


def test_batched_broadcast():
    poses = SE2(torch.randn(4, 3))
    pts = torch.randn(4, 7, 2)
    out = poses.apply(pts)
    assert out.shape == (4, 7, 2)
    torch.testing.assert_close(out[2], poses[2].apply(pts[2]))
    assert poses.compose(poses.inverse()).data.abs().max() < 1e-5
