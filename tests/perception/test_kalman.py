"""The optional constant-velocity Kalman filter: tracks, rejects outliers, coasts, resets."""

import math

import numpy as np
import pytest

from stereotrack.perception.kalman import (
    ConstantVelocityKF,
    KalmanParams,
    make_filter,
    turn_motion,
)


def test_tracks_a_walker_better_than_raw_measurements():
    rng = np.random.default_rng(0)
    kf = ConstantVelocityKF(KalmanParams(accel_sigma=0.5, meas_sigma=0.1))
    t = np.arange(0, 10, 1 / 30)
    truth = np.stack([1.0 * t, 0.5 * t], axis=1)
    raw = truth + rng.normal(0, 0.1, truth.shape)
    out = np.array([kf.step(tk, tuple(z))[:2] for tk, z in zip(t, raw, strict=True)])
    late = t > 3
    err_raw = np.sqrt(np.mean(np.sum((raw - truth) ** 2, axis=1)[late]))
    err_kf = np.sqrt(np.mean(np.sum((out - truth) ** 2, axis=1)[late]))
    assert err_kf < 0.6 * err_raw
    assert kf.x[2:] == pytest.approx([1.0, 0.5], abs=0.1)  # it learnt the velocity


def test_gates_outliers_and_coasts_then_resets():
    kf = ConstantVelocityKF(KalmanParams(meas_sigma=0.05, max_coast=0.5))
    for k in range(60):
        kf.step(k / 30, (k / 30, 0.0))
    x, y, valid = kf.step(2.0, (5.0, 5.0))  # an outlier: rejected, the prediction stands
    assert valid and x == pytest.approx(2.0, abs=0.05) and y == pytest.approx(0.0, abs=0.05)
    x, _, valid = kf.step(2.3, None)  # a dropout: coasting along
    assert valid and x == pytest.approx(2.3, abs=0.05)
    assert kf.step(2.7, None)[2] is False  # coasted too long: lost
    assert kf.step(2.8, (9.0, 9.0)) == (9.0, 9.0, True)  # a new track


def test_robot_frame_round_trip():
    kf = ConstantVelocityKF(KalmanParams())
    pose = (1.0, 2.0, math.pi / 2)
    x, y, valid = kf.step_in(0.0, (3.0, -1.0), pose)
    assert valid and (x, y) == pytest.approx((3.0, -1.0))


def _circle(t, R=3.0, v=1.0):
    a = v / R * t
    return (R * math.cos(a), R * math.sin(a)), (-v * math.sin(a), v * math.cos(a))


def _heading_error(f, vel):
    d = math.atan2(f.x[3], f.x[2]) - math.atan2(vel[1], vel[0])
    return (d + math.pi) % (2 * math.pi) - math.pi


def test_the_turn_model_follows_an_arc_without_the_constant_velocity_lag():
    """On a 3 m circle at 1 m/s the constant-velocity filter's velocity points along an
    earlier tangent; the coordinated turn learns ω = v/R and has no such lag."""
    out = {}
    for model in ("cv", "turn"):
        f = make_filter(KalmanParams(model=model, accel_sigma=0.5, meas_sigma=0.05))
        errs = []
        for k in range(600):
            t = k / 30
            z, vel = _circle(t)
            f.step(t, z)
            if t > 10:
                errs.append(_heading_error(f, vel))
        out[model] = np.mean(errs)
    assert math.degrees(out["cv"]) < -2.0  # lags the turn (clockwise of the true heading)
    assert abs(math.degrees(out["turn"])) < 0.1
    assert f.x[4] == pytest.approx(1 / 3, rel=1e-3)


def test_turn_motion_jacobian_against_finite_differences():

    for w in (0.0, 1e-6, 0.4, -2.0):
        state = np.array([0.3, -1.0, 0.8, -0.5, w])
        _, F = turn_motion(state, 1 / 30)
        num = np.empty((5, 5))
        for j in range(5):
            h = np.zeros(5)
            h[j] = 1e-6
            up, down = turn_motion(state + h, 1 / 30)[0], turn_motion(state - h, 1 / 30)[0]
            num[:, j] = (up - down) / 2e-6
        assert np.allclose(F, num, atol=1e-8), w


def test_turn_motion_is_the_exact_arc():

    (x0, y0), (vx, vy) = _circle(0.0)
    moved, _ = turn_motion(np.array([x0, y0, vx, vy, 1 / 3]), 2.0)
    (x1, y1), (wx, wy) = _circle(2.0)
    assert moved[:4] == pytest.approx([x1, y1, wx, wy], abs=1e-12)


def test_the_turn_model_at_rest_and_after_a_stop_stays_finite_and_bounded():
    f = make_filter(KalmanParams(model="turn", max_turn=3.0))
    rng = np.random.default_rng(1)
    for k in range(300):  # a person standing: ω unobserved, the filter stays put
        x, y, valid = f.step(k / 30, tuple(rng.normal(0.0, 0.05, 2)))
        assert valid and math.isfinite(x) and math.isfinite(y)
    assert abs(f.x[4]) <= 3.0 and np.all(np.isfinite(f.P))
    assert math.hypot(x, y) < 0.1
    assert f.velocity_in((0.0, 0.0, math.pi / 2)) == pytest.approx((f.x[3], -f.x[2]))


def _stop_and_go(t):
    """A walker at 1 m/s along x who brakes at 1 m/s² from t = 5.5 s, stands 3 s, walks on."""
    if t < 5.5:
        return t, 1.0
    if t < 6.5:
        return 5.5 + (t - 5.5) - 0.5 * (t - 5.5) ** 2, 6.5 - t
    if t < 9.5:
        return 6.0, 0.0
    if t < 10.5:
        return 6.0 + 0.5 * (t - 9.5) ** 2, t - 9.5
    return 6.5 + (t - 10.5), 1.0


def test_the_walker_filter_is_smooth_while_walking_and_quick_to_stop():
    """The walker's two models interacting: while the person walks steadily (the stride's
    sway on the measurements) the steady model carries the estimate, and smooths it nearly
    as well as that model alone; when they stop the manoeuvring model takes over, and the
    estimate runs on past the stopped person by less than the steady model alone lets it."""
    steady = dict(accel_sigma=0.3, meas_sigma=0.1, turn_sigma=0.2)
    quick = dict(accel_sigma=4.0, meas_sigma=0.1, turn_sigma=3.0)
    out = {}
    models = {
        "steady": dict(model="turn", **steady),
        "quick": dict(model="turn", **quick),
        "walker": dict(model="walker", manoeuvre_accel_sigma=4.0, **steady),
    }
    for name, kw in models.items():
        rng = np.random.default_rng(0)
        f = make_filter(KalmanParams(gate=1e9, **kw))
        walk, over, mu_walk, mu_stop = [], [], [], []
        for k in range(450):
            t = k / 30
            s, v = _stop_and_go(t)
            sway = 0.025 * math.sin(2 * math.pi * 0.8 * t) if v > 0.3 else 0.0
            x, y, _ = f.step(t, (s + rng.normal(0, 0.01), sway + rng.normal(0, 0.01)))
            if 2 < t < 5.5 or t > 12:
                walk.append(math.hypot(x - s, y))
                mu_walk.append(getattr(f, "mu", [1.0])[0])
            if 5.5 <= t < 8:
                over.append(x - s)
                mu_stop.append(getattr(f, "mu", [1.0, 0.0])[-1])
        out[name] = (np.sqrt(np.mean(np.square(walk))), max(over))
        if name == "walker":
            assert np.mean(mu_walk) > 0.7 and max(mu_stop) > 0.5
    assert out["walker"][0] < 0.8 * out["quick"][0]
    assert out["walker"][0] < 1.3 * out["steady"][0]
    assert out["walker"][1] < 0.7 * out["steady"][1]


@pytest.mark.parametrize("model", ["cv", "turn", "walker"])
def test_a_new_track_starts_at_a_given_velocity(model):
    """Given the people tracker's velocity (robot axes), a new track starts at it in the
    filter's ground frame, with σ_v = 0.5 m/s, and learns a walker's velocity sooner than
    from rest."""
    f = make_filter(KalmanParams(model=model))
    f.step_in(0.0, (1.0, 0.0), (0.0, 0.0, math.pi / 2), velocity=(1.0, 0.0))
    assert f.x[2:4] == pytest.approx([0.0, 1.0]) and f.P[2, 2] == pytest.approx(0.25)
    errors = {}
    for given in (None, (1.0, 0.0)):
        f = make_filter(KalmanParams(model=model, accel_sigma=0.5, meas_sigma=0.1))
        for k in range(16):  # half a second of a walker at 1 m/s along x
            f.step(k / 30, (k / 30, 0.0), given)
        errors[given] = abs(f.x[2] - 1.0)
    assert errors[(1.0, 0.0)] < 0.5 * errors[None]
