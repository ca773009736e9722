"""The optional constant-velocity Kalman filter: tracks, rejects outliers, coasts, resets."""

import math

import numpy as np
import pytest

from stereotrack.perception.kalman import ConstantVelocityKF, KalmanParams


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
