"""Known values and properties of holo.geometry.visibility (what cameras see of a BEV grid)."""

import pytest
import torch
from hypothesis import given, settings
from hypothesis import strategies as st

from holo.errors import InputError
from holo.geometry import GridSpec
from holo.geometry.visibility import camera_visibility

GRID = GridSpec(40, 40, 0.5)  # 20 m x 20 m, ego at pixel (20, 20)
EGO = torch.zeros(1, 1, 2)


def _pixel_of(forward_m: float, left_m: float) -> tuple[int, int]:
    """(row, column) of the pixel holding an ego point (docs/conventions.md)."""
    return int(GRID.height / 2 - forward_m / GRID.mpp), int(GRID.width / 2 - left_m / GRID.mpp)


def test_open_ground_is_all_seen():
    assert camera_visibility(torch.zeros(1, 40, 40, dtype=torch.bool), EGO, GRID).all()


def test_a_wall_ahead_hides_what_lies_behind_it_and_shows_its_face():
    occ = torch.zeros(1, 40, 40, dtype=torch.bool)
    r_face, _ = _pixel_of(5.0, 0.0)  # a wall 5 m ahead, 4 m wide, 2 m deep
    _, c_left = _pixel_of(0.0, 2.0)
    _, c_right = _pixel_of(0.0, -2.0)
    occ[0, r_face - 3 : r_face + 1, c_left:c_right] = True
    seen = camera_visibility(occ, EGO, GRID)[0]
    assert seen[r_face, 20]  # the face towards the camera
    assert not seen[r_face - 3, 20]  # the wall's far row
    assert not seen[_pixel_of(8.0, 0.0)]  # the ground 8 m ahead, behind the wall
    assert seen[_pixel_of(3.0, 0.0)]  # in front of it
    assert seen[_pixel_of(8.0, 6.0)]  # beside it, in the open
    assert seen[_pixel_of(-8.0, 0.0)]  # behind the camera


def test_a_second_camera_sees_round_the_wall():
    occ = torch.zeros(1, 40, 40, dtype=torch.bool)
    r, _ = _pixel_of(2.0, 0.0)
    _, c = _pixel_of(0.0, 0.5)
    occ[0, r - 1 : r + 1, c : c + 2] = True  # a 1 m post 2 m ahead
    target = _pixel_of(6.0, 0.0)
    assert not camera_visibility(occ, EGO, GRID)[0][target]
    two = torch.tensor([[[0.0, 0.0], [0.0, 3.0]]])  # and a camera 3 m to the left
    assert camera_visibility(occ, two, GRID)[0][target]


@settings(max_examples=20, deadline=None)
@given(
    st.lists(st.tuples(st.integers(0, 39), st.integers(0, 39)), min_size=1, max_size=12),
    st.tuples(st.floats(-4, 4), st.floats(-4, 4)),
)
def test_more_occluders_never_show_more(cells, origin):
    """Monotone: adding an occluder can only hide pixels; and every occluder-free grid is all seen."""
    o = torch.tensor([[origin]], dtype=torch.float32)
    occ = torch.zeros(1, 40, 40, dtype=torch.bool)
    before = camera_visibility(occ, o, GRID)
    assert before.all()
    for r, c in cells:
        occ[0, r, c] = True
        after = camera_visibility(occ, o, GRID)
        assert not (after & ~before).any()
        before = after


def test_bad_shapes_are_refused():
    with pytest.raises(InputError, match="occluders must be"):
        camera_visibility(torch.zeros(1, 10, 10, dtype=torch.bool), EGO, GRID)
    with pytest.raises(InputError, match="origins_m"):
        camera_visibility(torch.zeros(1, 40, 40, dtype=torch.bool), torch.zeros(2, 1, 2), GRID)
