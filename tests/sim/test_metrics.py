"""Summary metrics (sim/metrics.py) against hand-computed values."""

import math

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from stereotrack.sim.metrics import CAPTURE_DWELL, capture_index, tracking_metrics


def test_capture_and_errors_by_hand():
    """Rows every 0.5 s: the first stay of 2 s within ±0.2 m starts at row 4 (rows 4–7 last
    4 × 0.5 s); the short visit at row 2 does not count. The figures cover rows 4 on."""
    t = np.arange(10) * 0.5
    e_d = np.array([1.0, 0.5, 0.1, 0.3, 0.1, -0.1, 0.1, 0.1, 0.3, 0.1])
    e_phi = np.radians([10, 5, 1, 1, 2, -2, 2, 2, 2, 2])
    m = tracking_metrics(t, e_d, e_phi)
    assert CAPTURE_DWELL == 2.0
    assert capture_index(t, e_d) == 4 and m["capture_time"] == 2.0
    after = e_d[4:]
    assert m["rms_distance_error"] == math.sqrt(np.mean(after**2))
    assert math.isclose(m["mean_distance_error"], np.mean(after))
    assert math.isclose(m["std_distance_error"], np.std(after))
    assert math.isclose(m["rms_bearing_error_deg"], 2.0)
    assert m["max_distance_error"] == 0.3  # the excursion at row 8 counts


def test_a_stay_shorter_than_the_dwell_is_no_capture():
    """A robot that never moves: a person walking by passes through the band for 1.5 s at the
    end of the run. That is not a capture."""
    t = np.arange(30) * 0.5
    e_d = np.concatenate([np.full(27, 1.0), [0.1, 0.0, -0.1]])
    m = tracking_metrics(t, e_d, np.zeros(30))
    assert m["capture_time"] is None and m["rms_distance_error"] is None
    assert m["std_distance_error"] is None and m["max_distance_error"] is None


def test_a_stay_of_exactly_the_dwell_counts():
    t = np.arange(12) * 0.5
    e_d = np.concatenate([np.full(8, 1.0), np.zeros(4)])  # rows 8–11: 4 × 0.5 s = 2 s
    assert capture_index(t, e_d) == 8


@settings(max_examples=200, deadline=None)
@given(st.lists(st.floats(-0.2, 0.2, allow_nan=False), min_size=3, max_size=50))
def test_rms_splits_into_mean_and_std(values):
    e = np.array(values)
    m = tracking_metrics(np.arange(e.size, dtype=float), e, np.zeros(e.size))
    rms, mean, std = m["rms_distance_error"], m["mean_distance_error"], m["std_distance_error"]
    assert math.isclose(rms**2, mean**2 + std**2, rel_tol=1e-9, abs_tol=1e-15)
