"""The high-level loop's lost-target policy: track, hold, then search toward the last bearing."""

import math

import pytest
from hypothesis import given
from hypothesis import strategies as st

from stereotrack.control.follower import HOLD, SEARCH, TRACK, FollowerParams, TargetFollower
from stereotrack.control.fuzzy import load_fis, shipped_fis_path

DIST = load_fis(shipped_fis_path("distance"))
ANGLE = load_fis(shipped_fis_path("angle"))


def follower(**kw):
    return TargetFollower(
        DIST, ANGLE, FollowerParams(d_d=1.0, hold_time=0.5, search_rate=0.8, **kw)
    )


def test_tracking_uses_eq_15_to_18():
    f = follower()
    v, w = f.update(0.0, 3.0, -1.0, True)  # ahead, to the right
    e_d, e_phi = math.hypot(3, 1) - 1.0, math.atan2(1.0, 3.0)
    assert f.mode == TRACK and (f.e_d, f.e_phi) == pytest.approx((e_d, e_phi))
    assert (v, w) == pytest.approx((DIST(e_d), ANGLE(e_phi))) and w < 0


@pytest.mark.parametrize(("y", "sign"), [(-1.0, -1.0), (1.0, 1.0)])
def test_hold_then_search_toward_last_bearing(y, sign):
    f = follower()
    refs = f.update(0.0, 2.0, y, True)
    assert f.update(0.3, math.nan, math.nan, False) == refs and f.mode == HOLD
    v, w = f.update(0.6, math.nan, math.nan, False)
    assert f.mode == SEARCH and v == 0.0 and w == pytest.approx(sign * 0.8)
    assert math.isnan(f.e_d)
    f.update(0.9, 2.0, 0.0, True)
    assert f.mode == TRACK  # reacquired


@given(
    st.lists(
        st.tuples(
            st.floats(allow_nan=True, allow_infinity=True),
            st.floats(allow_nan=True, allow_infinity=True),
            st.booleans(),
        ),
        max_size=30,
    )
)
def test_references_are_always_finite(inputs):
    f = follower()
    for k, (x, y, valid) in enumerate(inputs):
        v, w = f.update(0.1 * k, x, y, valid)
        assert math.isfinite(v) and math.isfinite(w)
