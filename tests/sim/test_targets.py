"""Target paths: the paper's circle and rectangle, and polylines with pauses."""

import math

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from stereotrack.sim.worlds.targets import CirclePath, PolylinePath, RectanglePath


def speed_along(path, t0, t1, n=20001):
    t = np.linspace(t0, t1, n)
    x, y = path.positions(t)
    return np.hypot(np.diff(x), np.diff(y)) / np.diff(t)


def test_circle_is_eq_21_at_one_metre_per_second():
    c = CirclePath()
    assert c.position(0.0) == pytest.approx((4.0, 1.0))
    assert c.speed == pytest.approx(1.0)
    assert np.allclose(speed_along(c, 0, 30), 1.0, atol=1e-6)
    # a quarter turn of radius 3 at 1 m/s takes 3π/2 s
    assert c.position(1.5 * math.pi) == pytest.approx((1.0, 4.0))
    assert c.heading(0.0) == pytest.approx(math.pi / 2)  # walking +y (CCW) at the start


def test_printed_eq_21_phase_rate_is_three_metres_per_second():
    assert CirclePath(phase_rate=1.0).speed == pytest.approx(3.0)


def test_rectangle_corners_and_speed():
    r = RectanglePath()  # 4 × 3 from (0, 0), CCW
    assert r.position(0.0) == pytest.approx((0.0, 0.0))
    assert r.position(4.0) == pytest.approx((4.0, 0.0))
    assert r.position(7.0) == pytest.approx((4.0, 3.0))
    assert r.position(11.0) == pytest.approx((0.0, 3.0))
    assert r.position(14.0) == pytest.approx((0.0, 0.0))
    assert r.period == pytest.approx(14.0)
    assert np.allclose(speed_along(r, 0.0, 28.0, 28001)[:-1], 1.0, atol=1e-6)
    assert r.heading(1.0) == pytest.approx(0.0) and r.heading(5.0) == pytest.approx(math.pi / 2)


def test_clockwise_rectangle_goes_up_first():
    r = RectanglePath(clockwise=True)
    assert r.position(3.0) == pytest.approx((0.0, 3.0))


def test_polyline_pauses_and_stops():
    p = PolylinePath(
        waypoints=[(0, 0), (2, 0), (2, 1)], speed=0.5, pauses=[1.0, 2.0, 0.0], loop=False
    )
    assert p.position(0.5) == pytest.approx((0.0, 0.0))  # waiting at the start
    assert p.position(1.0 + 4.0 + 1.0) == pytest.approx((2.0, 0.0))  # pausing at the corner
    assert p.position(100.0) == pytest.approx((2.0, 1.0))  # stopped at the end
    assert p.heading(6.0) == pytest.approx(0.0)  # during the pause: the way it came


@given(st.floats(-100, 100))
def test_scalar_and_array_positions_agree(t):
    polyline = PolylinePath(
        waypoints=[(0, 0), (1, 2), (3, 1)], speed=0.7, pauses=[0.5, 0, 1], loop=True
    )
    for path in (CirclePath(), RectanglePath(), polyline):
        x, y = path.position(t)
        xa, ya = path.positions(np.array([t]))
        assert x == pytest.approx(xa[0], abs=1e-9) and y == pytest.approx(ya[0], abs=1e-9)


def test_polyline_rejects_bad_input():
    with pytest.raises(ValueError, match="waypoints"):
        PolylinePath(waypoints=[(0, 0)])
    with pytest.raises(ValueError, match="pauses"):
        PolylinePath(waypoints=[(0, 0), (1, 0)], pauses=[1.0])
