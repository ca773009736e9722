"""The feed-forward of the target's velocity: its filter against the matrix Kalman filter of
perception/ (an independent implementation of the same model), the law against a hand
computation, and what it is for — removing the lag a static fuzzy map has behind a moving
person."""

from __future__ import annotations

import math

import numpy as np
import pytest

from stereotrack.control.follower import FollowerParams, TargetFollower, VelocityFilter
from stereotrack.control.fuzzy import load_fis, shipped_fis_path
from stereotrack.perception.kalman import ConstantVelocityKF, KalmanParams
from stereotrack.sim import batch
from stereotrack.sim.config import load_scenario

DIST = load_fis(shipped_fis_path("distance"))
ANGLE = load_fis(shipped_fis_path("angle"))


def test_the_velocity_filter_is_the_constant_velocity_kalman_filter():
    rng = np.random.default_rng(4)
    q, r = 1.3, 0.07
    ours = VelocityFilter(q, r)
    ref = ConstantVelocityKF(KalmanParams(accel_sigma=q, meas_sigma=r, gate=1e12, max_coast=1e9))
    t = 0.0
    for _ in range(400):
        t += float(rng.choice([1 / 30, 2 / 30, 0.1]))
        z = (math.cos(t) * 3 + rng.normal(0, r), math.sin(t) * 3 + rng.normal(0, r))
        vx, vy = ours.update(t, *z)
        ref.step(t, z)
        assert (vx, vy) == pytest.approx(tuple(ref.x[2:]), rel=1e-9, abs=1e-12)
        assert (ours.x, ours.y) == pytest.approx(tuple(ref.x[:2]), rel=1e-9, abs=1e-12)


def test_the_feed_forward_adds_the_heading_and_lateral_components():
    """A target walking at (0.8, 0.3) m/s (robot frame, robot at rest facing +x), 1.1 m ahead
    at the last frame: once the filter has converged, v gains 0.8 and ω gains 0.3 / 1.1 over
    the fuzzy outputs."""
    params = FollowerParams(d_d=1.0, feedforward=True)
    f = TargetFollower(DIST, ANGLE, params)
    vx, vy = 0.8, 0.3
    for k in range(3000):
        t = k / 30
        x, y = 1.1 + vx * (t - 2999 / 30), vy * (t - 2999 / 30)
        v_ref, omega_ref = f.update(t, x, y, True)
    assert (x, y) == pytest.approx((1.1, 0.0))
    e_d, e_phi = math.hypot(x, y) - 1.0, -math.atan2(y, x)
    assert v_ref == pytest.approx(DIST(e_d) + vx, abs=1e-6)
    assert omega_ref == pytest.approx(ANGLE(e_phi) + vy / math.hypot(x, y), abs=1e-6)
    off = TargetFollower(DIST, ANGLE, FollowerParams(d_d=1.0))
    assert off.update(t, x, y, True) == (DIST(e_d), ANGLE(e_phi))
    # faded: at e_d = 0.1 of a 0.4 m fade three quarters are left; the ω term's own gain
    faded = FollowerParams(
        d_d=1.0, feedforward=True, feedforward_fade=0.4, feedforward_turn_gain=0.5
    )
    f = TargetFollower(DIST, ANGLE, faded)
    for k in range(3000):
        t = k / 30
        x, y = 1.1 + vx * (t - 2999 / 30), vy * (t - 2999 / 30)
        v_ref, omega_ref = f.update(t, x, y, True)
    assert v_ref == pytest.approx(DIST(e_d) + 0.75 * vx, abs=1e-6)
    assert omega_ref == pytest.approx(ANGLE(e_phi) + 0.75 * 0.5 * vy / 1.1, abs=1e-6)


def test_while_held_the_target_walks_on_and_the_sum_stays_in_the_controllers_span():
    f = TargetFollower(DIST, ANGLE, FollowerParams(d_d=1.0, feedforward=True, hold_time=1.0))
    for k in range(300):
        f.update(k / 30, 1.5 + 3.0 * k / 30, 0.0, True)  # running away at 3 m/s
    hi = max(DIST(x) for x in DIST.input_range)
    assert f.v_ref == pytest.approx(hi)  # fuzzy + 3 m/s, capped at the map's own end
    t_seen = 299 / 30
    f.update(t_seen + 0.5, math.nan, math.nan, False)
    assert f.mode == "hold"
    # the held point moved on 1.5 m with the target's velocity (3 m/s, converged)
    assert f.e_d == pytest.approx(1.5 + 3.0 * t_seen + 1.5 - 1.0, rel=1e-4)


def test_feed_forward_removes_the_lag_behind_a_walking_person():
    """Model world, ideal perception, d_d = 1 m, the circle at 1.5 m/s: the RMS distance error
    after capture falls to at most half, the bearing error does not rise."""
    sets = ["tracker.enabled=false", 'scene.room.layout="none"', 'world="model"',
            'perception="ideal"', "duration=30.0", "target.phase_rate=0.5"]  # fmt: skip
    off, on = batch.run_batch([
        load_scenario("follow_circle", sets),
        load_scenario("follow_circle", [*sets, "controller.feedforward=true"]),
    ])  # fmt: skip
    a, b = off.summary, on.summary
    assert a.capture_time is not None and b.capture_time is not None
    assert b.rms_distance_error <= 0.5 * a.rms_distance_error
    assert b.rms_bearing_error_deg <= 1.1 * a.rms_bearing_error_deg


def test_feed_forward_halves_the_lag_in_the_papers_circle():
    """paper_circle (d_d = 0), noisy perception, four seeds: with the d_d = 0 settings (gain
    0.5, no ω term, faded over 0.2 m) the RMS distance error after capture falls to at most
    half the paper controller's, and neither the bearing error nor the torque RMS rises by more
    than 10 %."""
    ff = ["controller.feedforward=true", "controller.feedforward_gain=0.5",
          "controller.feedforward_turn_gain=0.0", "controller.feedforward_fade=0.2"]  # fmt: skip

    def seeds(sets):
        return batch.run_batch(
            [load_scenario("paper_circle", ['perception="noisy"', f"seed={s}", *sets])
             for s in range(4)]
        )  # fmt: skip

    runs = {"paper": seeds([]), "ff": seeds(ff)}
    mean = {
        name: {
            key: np.mean([getattr(r.summary, key) for r in results])
            for key in ("rms_distance_error", "rms_bearing_error_deg", "torque_rms")
        }
        for name, results in runs.items()
    }
    a, b = mean["paper"], mean["ff"]
    assert b["rms_distance_error"] <= 0.5 * a["rms_distance_error"]
    assert b["rms_bearing_error_deg"] <= 1.1 * a["rms_bearing_error_deg"]
    assert b["torque_rms"] <= 1.1 * a["torque_rms"]
