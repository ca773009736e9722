"""Eq. 15–16 and the bearing sign convention (CONTRACT: Table 1 bearings are positive right)."""

import math

import pytest
from hypothesis import given
from hypothesis import strategies as st

from stereotrack.control.errors import to_robot_frame, tracking_errors

coord = st.floats(-20, 20, allow_nan=False)


def test_target_to_the_right_is_positive():
    e_d, e_phi = tracking_errors(2.0, -2.0, 0.0, 0.0)  # REP-103: y < 0 is right
    assert e_d == pytest.approx(math.hypot(2, 2))
    assert e_phi == pytest.approx(math.pi / 4)


def test_desired_distance_and_bearing_are_subtracted():
    e_d, e_phi = tracking_errors(3.0, 0.0, 1.0, 0.1)
    assert (e_d, e_phi) == pytest.approx((2.0, -0.1))


def test_target_behind_is_not_mistaken_for_ahead():
    _, e_phi = tracking_errors(-1.0, -0.01, 0.0, 0.0)
    assert abs(e_phi) > 3.0


@given(coord, coord, st.floats(-math.pi, math.pi))
def test_errors_wrap(x, y, phi_d):
    _, e_phi = tracking_errors(x, y, 0.0, phi_d)
    assert -math.pi <= e_phi < math.pi


@given(coord, coord, coord, coord, st.floats(-10, 10))
def test_robot_frame_preserves_distance(px, py, x, y, th):
    xr, yr = to_robot_frame(px, py, x, y, th)
    assert math.hypot(xr, yr) == pytest.approx(math.hypot(px - x, py - y), abs=1e-9)


def test_robot_frame_axes():
    # robot at (1, 1) facing +y: a point at (1, 3) is 2 m ahead, one at (0, 1) 1 m to the left
    assert to_robot_frame(1, 3, 1, 1, math.pi / 2) == pytest.approx((2.0, 0.0))
    assert to_robot_frame(0, 1, 1, 1, math.pi / 2) == pytest.approx((0.0, 1.0))
