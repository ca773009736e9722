"""The follow_* scenarios' fuzzy maps (follow_distance.fis, follow_angle.fis): Table 1's rules
verbatim, and control curves that are monotone and Lipschitz with the bounds their files
state — against the exact Mamdani centroid, not the fast table; and the PD loop's smoothing of
its references."""

from __future__ import annotations

import numpy as np
import pytest

from stereotrack.control.fuzzy import load_fis, shipped_fis_path
from stereotrack.control.pd import SpeedController, SpeedLoopParams
from stereotrack.control.robot import RobotParams

BOUNDS = {"follow_distance": 2.5, "follow_angle": 11.0}
"""Lipschitz bounds [(m/s)/m], [(rad/s)/rad]; the paper's maps reach 64 and 35."""


@pytest.mark.parametrize("name, paper", [("follow_distance", "distance"),
                                         ("follow_angle", "angle")])  # fmt: skip
def test_the_follow_maps_keep_table_1s_rules(name, paper):
    ours, theirs = (load_fis(shipped_fis_path(n)) for n in (name, paper))
    assert ours.rules == theirs.rules
    assert len(ours.input_mfs) == len(theirs.input_mfs)
    assert [m.name for m in ours.output_mfs] == [m.name for m in theirs.output_mfs]


@pytest.mark.parametrize("name", BOUNDS)
def test_the_follow_maps_are_monotone_and_lipschitz(name):
    c = load_fis(shipped_fis_path(name))
    lo, hi = c.input_range
    x = np.linspace(lo, hi, 20001)
    y = np.array([c.exact(float(v)) for v in x])
    step = np.diff(y)
    sign = 1.0 if name == "follow_distance" else -1.0  # Table 1: e_φ > 0 → ω < 0
    assert np.all(sign * step >= -1e-9)  # monotone
    assert np.max(np.abs(step) / np.diff(x)) <= BOUNDS[name]
    assert c.exact(0.0) == pytest.approx(0.0, abs=1e-12)  # at the set point, nothing to do
    # no gap: the curve passes through every output between its ends
    assert np.max(np.abs(step)) <= BOUNDS[name] * (x[1] - x[0]) + 1e-9


def test_the_paper_maps_break_those_bounds():
    """What the follow maps fix: the paper's distance map rises 0 → 1.1 m/s within 5 cm."""
    c = load_fis(shipped_fis_path("distance"))
    assert c.exact(0.05) - c.exact(0.0) > 1.0


def test_smoothed_references_rise_without_overshoot():
    """A step of v_ref and ω_ref through the smoothing (two lags of τ/2, a = 1 − e^(−2h/τ)
    each, b = 1 − a): after k control periods the law sees 1 − (1 + k·a)·bᵏ (the closed form
    of the cascade fed a held step), monotone and never above the step, and within 2 % of the
    continuous two-lag response 1 − (1 + s)e^(−s), s = 2t/τ."""
    robot, h, tau = RobotParams(), 1 / 120, 0.2
    law = SpeedController(robot, SpeedLoopParams(reference_tau=tau), h)
    a = -np.expm1(-2 * h / tau)
    seen = []
    for _ in range(240):
        law(1.0, 2.0, 0.0, 0.0)
        seen.append((law._v2, law._w2))
    v, w = np.array(seen).T
    k = np.arange(1, 241)
    closed = 1 - (1 + k * a) * (1 - a) ** k
    np.testing.assert_allclose(v, closed, rtol=1e-12, atol=1e-15)
    np.testing.assert_allclose(w, 2 * closed, rtol=1e-12, atol=1e-15)
    assert np.all(np.diff(v) > 0) and v[-1] < 1.0
    s_ = 2 * k * h / tau
    assert np.max(np.abs(v - (1 - (1 + s_) * np.exp(-s_)))) < 0.02
    # without it the law sees the step at once: its first torques differ
    off = SpeedController(robot, SpeedLoopParams(), h)(1.0, 2.0, 0.0, 0.0)
    on = SpeedController(robot, SpeedLoopParams(reference_tau=tau), h)(1.0, 2.0, 0.0, 0.0)
    assert abs(on[0]) < abs(off[0])
