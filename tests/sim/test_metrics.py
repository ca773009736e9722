"""Summary metrics (sim/metrics.py) against hand-computed values."""

import math

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from stereotrack.sim import metrics
from stereotrack.sim.metrics import capture_index, tracking_metrics


def test_capture_and_errors_by_hand():
    t = np.arange(8) * 0.5
    e_d = np.array([1.0, 0.5, 0.1, 0.3, 0.1, -0.1, 0.1, 0.1])  # leaves the band at row 3
    e_phi = np.radians([10, 5, 1, 1, 2, -2, 2, 2])
    m = tracking_metrics(t, e_d, e_phi)
    assert capture_index(e_d) == 4 and m["capture_time"] == 2.0
    after = e_d[4:]
    assert m["rms_distance_error"] == math.sqrt(np.mean(after**2))
    assert m["mean_distance_error"] == np.mean(after) == 0.05
    assert math.isclose(m["std_distance_error"], np.std(after))
    assert math.isclose(m["rms_bearing_error_deg"], 2.0)
    assert m["max_distance_error"] == 0.3  # from the first entry into the band (row 2)


def test_never_captured():
    m = tracking_metrics(np.arange(3.0), np.array([1.0, 0.1, 0.9]), np.zeros(3))
    assert m["capture_time"] is None and m["std_distance_error"] is None
    assert m["mean_distance_error"] is None and m["max_distance_error"] == 0.9


@settings(max_examples=200, deadline=None)
@given(st.lists(st.floats(-0.2, 0.2, allow_nan=False), min_size=1, max_size=50))
def test_rms_splits_into_mean_and_std(values):
    e = np.array(values)
    m = tracking_metrics(np.arange(e.size, dtype=float), e, np.zeros(e.size))
    rms, mean, std = m["rms_distance_error"], m["mean_distance_error"], m["std_distance_error"]
    assert math.isclose(rms**2, mean**2 + std**2, rel_tol=1e-9, abs_tol=1e-15)


def test_a_loss_is_a_gap_longer_than_the_hold_time():
    """Frames at 10 Hz: unseen before the first sighting (not dropped), a 0.3 s gap (bridged
    by a 0.5 s hold: three dropped frames), a 0.8 s gap (one loss, eight dropped), and a gap
    still open at the end (one more loss)."""
    valid = [0, 0, 1, 1, 0, 0, 0, 1, 0, 0, 0, 0, 0, 0, 0, 0, 1, 1, 0, 0, 0, 0, 0, 0, 0]
    t = np.arange(len(valid)) / 10.0
    assert metrics.target_losses(t, np.array(valid, bool), 0.5) == (2, 18)
    assert metrics.target_losses(t, np.array(valid, bool), 0.25) == (3, 18)
    assert metrics.target_losses(t[:5], np.zeros(5, bool), 0.5) == (0, 0)


def test_a_capture_needs_a_dwell_in_the_band():
    """A robot that never moves, its person passing through the band in the last rows: no
    capture with the dwell (1 s at 120 Hz = 120 rows), one without it."""
    e = np.concatenate([np.full(3600, 0.9), np.full(8, 0.1)])
    t = np.arange(e.size) / 120.0
    assert metrics.dwell_rows(120.0) == 120
    assert metrics.tracking_metrics(t, e, np.zeros(e.size), 120)["capture_time"] is None
    assert metrics.tracking_metrics(t, e, np.zeros(e.size))["capture_time"] == t[3600]
    e[-120:] = 0.1  # the last 120 rows, exactly the dwell
    assert metrics.capture_index(e, min_rows=120) == e.size - 120
