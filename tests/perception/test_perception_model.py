"""The analytic stereo error model and the noisy perception stage built on it."""

import math

import numpy as np
import pytest

from stereotrack.perception.model import IdealPerception, NoisyPerception, StereoErrorModel

MODEL = StereoErrorModel(focal_px=290.0, baseline=0.12, sigma_d=0.25, sigma_u=0.25)


def test_depth_from_disparity_and_sigma():
    z = np.array([1.0, 2.0, 5.0])
    assert np.allclose(MODEL.disparity(z), 290.0 * 0.12 / z)  # Z = f·B/δ
    assert np.allclose(MODEL.depth_sigma(z), z**2 * 0.25 / (290.0 * 0.12))


@pytest.mark.parametrize("z", [1.0, 3.0, 6.0])
def test_noisy_scatter_follows_the_model(z):
    stage = NoisyPerception(MODEL, np.random.default_rng(1))
    y = 0.3 * z  # 17° to the left
    est = np.array([stage(z, y)[:2] for _ in range(20000)])
    assert np.std(est[:, 0]) == pytest.approx(float(MODEL.depth_sigma(z)), rel=0.05)
    bearing = np.arctan2(est[:, 1], est[:, 0])
    # the column error seen as a bearing: σ_u/f·cos²(bearing) (u = f·tan(bearing))
    expected = 0.25 / 290.0 * math.cos(math.atan(0.3)) ** 2
    assert np.std(bearing) == pytest.approx(expected, rel=0.05)
    assert abs(np.median(est[:, 0]) - z) < 0.02 * z


def test_target_behind_is_not_seen():
    stage = NoisyPerception(MODEL, np.random.default_rng(0))
    assert stage(-1.0, 0.0)[2] is False
    assert IdealPerception()(-1.0, 0.0) == (-1.0, 0.0, True)


def test_same_generator_same_samples():
    a = NoisyPerception(MODEL, np.random.default_rng(5))
    b = NoisyPerception(MODEL, np.random.default_rng(5))
    assert [a(2.0, 0.1) for _ in range(10)] == [b(2.0, 0.1) for _ in range(10)]


def test_calibration_error_biases_the_analytic_model():
    """A baseline 10 % longer than assumed: disparities 10 % larger, ranges 1/1.1 short; an
    offset of +1 px at Z = 3 m (δ = 11.6 px) shortens the range by the same token."""
    exact = StereoErrorModel(focal_px=290.0, baseline=0.12, sigma_d=0.0, sigma_u=0.0)
    scaled = NoisyPerception(exact, np.random.default_rng(0), disparity_scale=1.1)
    assert scaled(3.0, 0.0)[0] == pytest.approx(3.0 / 1.1)
    shifted = NoisyPerception(exact, np.random.default_rng(0), disparity_offset=1.0)
    assert shifted(3.0, 0.0)[0] == pytest.approx(290 * 0.12 / (290 * 0.12 / 3.0 + 1.0))
