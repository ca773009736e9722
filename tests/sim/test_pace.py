"""Walkers who change pace and stop (per-segment speeds, an acceleration limit, pauses), the
torque-smoothness figures against a hand count, and a follower that stops well: it does not
close in below 60 % of d_d when the person stops, and moves off again without a jerk."""

from __future__ import annotations

import math

import numpy as np
import pytest
from pydantic import ValidationError

from stereotrack.sim import batch, metrics
from stereotrack.sim.config import load_scenario
from stereotrack.sim.results import COL
from stereotrack.sim.worlds.targets import PolylinePath


def knot_speeds(path: PolylinePath) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(knot times, cell lengths, cell mean speeds) of a path's table."""
    t, x, y = (np.asarray(a) for a in (path._t, path._x, path._y))
    ds, dt = np.hypot(np.diff(x), np.diff(y)), np.diff(t)
    return t, ds, np.divide(ds, dt, out=np.zeros_like(ds), where=dt > 0)


def test_segment_speeds_pauses_and_the_acceleration_limit():
    p = PolylinePath(waypoints=[[0, 0], [6, 0], [6, 4], [0, 4]], speeds=[0.5, 1.0, 1.5],
                     pauses=[0.0, 3.0, 0.0, 0.0], accel=1.0)  # fmt: skip
    t, ds, v = knot_speeds(p)
    moving = ds > 0
    # each segment's cruise speed is its own, never exceeded
    x, y = np.asarray(p._x)[1:], np.asarray(p._y)[1:]
    on = {0.5: (y == 0) & (x < 6), 1.0: (x == 6) & (y > 0), 1.5: (y == 4) & (x < 6)}
    for speed, cells in on.items():
        assert np.max(v[cells & moving]) == pytest.approx(speed, rel=1e-9)
    # mean speeds of neighbouring cells differ by no more than a = 1 m/s² allows
    dv = np.abs(np.diff(v[moving]))
    gap = 0.5 * (np.diff(t)[moving][1:] + np.diff(t)[moving][:-1])
    assert np.all(dv <= 1.0 * gap * 1.01 + 1e-9)
    # the 3 s stop at (6, 0), after slowing to it; the whole walk's time in closed form:
    # a trapezoid per segment (v²/a of ramps), plus the pause
    i = int(np.flatnonzero(~moving)[0])
    assert (p._x[i], p._y[i]) == (6.0, 0.0) and t[i + 1] - t[i] == pytest.approx(3.0)

    def trapezoid(length, v0, vc, v1):
        ramps = (vc * vc - v0 * v0) / 2 + (vc * vc - v1 * v1) / 2  # a = 1
        return (vc - v0) + (vc - v1) + (length - ramps) / vc

    # the 90° corner at (6, 4) is taken at √(a·ρ/sin 45°), ρ = 0.5 m: 0.84 m/s
    corner = math.sqrt(1.0 * 0.5 / math.sin(math.pi / 4))
    want = (trapezoid(6, 0, 0.5, 0) + 3.0 + trapezoid(4, 0, 1.0, corner)
            + trapezoid(6, corner, 1.5, 0))  # fmt: skip
    assert p.period == pytest.approx(want, rel=2e-3)  # the 1 cm cells' rounding
    at = int(np.flatnonzero((np.asarray(p._x) == 6.0) & (np.asarray(p._y) == 4.0))[0])
    assert v[at - 1] == pytest.approx(corner, rel=0.02) and v[at] == pytest.approx(corner, rel=0.02)


def test_a_loop_does_not_stop_at_its_seam():
    """A loop without a pause at its first waypoint is periodic: the speed just before the
    lap ends is the speed just after it starts, and the only standstills are the pauses."""
    p = PolylinePath(waypoints=[[0, 0], [5, 0], [5, 3], [0, 3]], speeds=[1.2, 0.8, 1.2, 0.8],
                     pauses=[0.0, 2.0, 0.0, 0.0], accel=1.0, loop=True)  # fmt: skip
    _, ds, v = knot_speeds(p)
    corner = math.sqrt(1.0 * 0.5 / math.sin(math.pi / 4))  # the seam is a 90° corner too
    assert v[0] == pytest.approx(v[-1], rel=0.05) and v[0] == pytest.approx(corner, rel=0.05)
    assert int(np.sum(ds == 0)) == 1  # the 2 s pause at (5, 0), nothing else
    t = np.linspace(0.0, 3 * p.period, 3001)
    x, y = p.positions(t)
    step = np.hypot(np.diff(x), np.diff(y)) / np.diff(t)
    assert np.max(step) <= 1.2 + 1e-6  # across the seams as well


def test_without_accel_the_walk_is_unchanged():
    a = PolylinePath(waypoints=[[0, 0], [3, 0], [3, 2]], speed=1.2, pauses=[0, 1.0, 0])
    b = PolylinePath(waypoints=[[0, 0], [3, 0], [3, 2]], speeds=[1.2, 1.2], pauses=[0, 1.0, 0])
    assert a.period == pytest.approx(3 / 1.2 + 1.0 + 2 / 1.2)
    t = np.linspace(0, a.period, 777)
    np.testing.assert_allclose(np.c_[a.positions(t)], np.c_[b.positions(t)], atol=1e-9)


@pytest.mark.parametrize("kw, said", [
    (dict(speeds=[1.0]), "speeds: 1 entries for 2 segments"),
    (dict(speeds=[1.0, 0.0]), "greater than 0"),
    (dict(accel=0.0), "greater than 0"),
])  # fmt: skip
def test_bad_paces_are_refused(kw, said):
    with pytest.raises(ValidationError, match=said):
        PolylinePath(waypoints=[[0, 0], [1, 0], [1, 1]], **kw)


def test_torque_smoothness_matches_a_hand_count():
    """Ten steps after a capture at step 2, at 10 Hz (1 s): the right wheel changes sign at
    3→4, 5→6 and 8→9 (a zero is no change: 6→7→8 is +, 0, +), the left never: 3 per
    second. The rate: the squared step changes of both wheels over their 18 pairs."""
    r = np.array([9.0, -9.0, 1.0, 2.0, -1.0, -1.0, 1.0, 0.0, 2.0, -2.0, -2.0, -2.0])
    left = np.full(12, 0.5)
    got = metrics.torque_smoothness(r, left, 2, 10.0)
    assert got["torque_sign_changes_per_s"] == pytest.approx(3.0)
    d = np.diff(r[2:])
    assert got["torque_rate_rms"] == pytest.approx(math.sqrt(np.sum(d * d) / 18) * 10.0)
    assert metrics.torque_smoothness(r, left, None, 10.0)["torque_rate_rms"] is None


def stop_and_go(**sets):
    """A person walking 8 m at 1.2 m/s (1 m/s²), standing 4 s, walking on 6 m; the robot
    1 m behind (the follow_pace controller: smooth maps, feed-forward, smoothed references),
    model world, ideal perception."""
    over = ['world="model"', 'perception="ideal"', "duration=24.0",
            "target.waypoints=[[0.0, 0.0], [8.0, 0.0], [14.0, 0.0]]", "target.speeds=[1.2, 1.2]",
            "target.pauses=[0.0, 4.0, 0.0]", "target.loop=false", "controller.reference_tau=0.15",
            *(f"{k}={v}" for k, v in sets.items())]  # fmt: skip
    (result,) = batch.run_batch([load_scenario("follow_pace", over)], keep_data=True)
    return result


def test_the_robot_stops_without_closing_in_and_moves_off_without_a_jerk():
    r = stop_and_go()
    d = r.data
    t = d[:, COL["t"]]
    dist = np.hypot(d[:, COL["true_x"]], d[:, COL["true_y"]])
    target_x = d[:, COL["target_x"]]
    still = np.r_[False, np.diff(target_x) == 0]
    edges = np.flatnonzero(np.diff(still.astype(int)))  # the standing runs' ends
    runs = [(t[a + 1], t[b]) for a, b in zip(edges[::2], edges[1::2], strict=False)]
    t_stop, t_go = next(r for r in runs if 5.0 < r[0] < 12.0)  # the pause at (8, 0)
    assert t_go - t_stop == pytest.approx(4.0, abs=0.05)
    assert np.min(dist[t > 2.0]) >= 0.6  # never closer than 0.6·d_d
    standing = (t > t_stop + 2.5) & (t < t_go)
    assert np.all(np.abs(dist[standing] - 1.0) < 0.1)  # it settled near d_d while they stood
    # moving off: the robot's acceleration stays within what the person's (1 m/s²) calls for
    v = d[:, COL["v"]]
    after = (t > t_go) & (t < t_go + 3.0)
    accel = np.diff(v)[after[1:]] * 120.0
    assert np.max(np.abs(accel)) < 2.0


def test_the_follow_pace_controller_keeps_the_distance_at_every_walking_pace():
    """Model world, ideal perception, d_d = 1 m, 60 s on the circle at 0.5, 1.0, 1.5 and
    1.8 m/s with follow_pace's controller: RMS distance error after capture ≤ 0.10 m at every
    pace (the paper's maps, whose speed set sits at 1.1 m/s, lag 0.19 m at 1.5 m/s and never
    capture at 1.8), and torques that hardly change sign."""
    pace = load_scenario("follow_pace").controller
    ours = [f'controller.distance_fis="{pace.distance_fis}"',
            f'controller.angle_fis="{pace.angle_fis}"', "controller.feedforward=true",
            f"controller.reference_tau={pace.reference_tau}"]  # fmt: skip
    speeds = (0.5, 1.0, 1.5, 1.8)
    cfgs = [
        load_scenario("follow_circle", ['world="model"', 'perception="ideal"', "duration=60.0",
                                        "tracker.enabled=false", 'scene.room.layout="none"',
                                        f"target.phase_rate={v / 3}", *extra])
        for extra in (ours, []) for v in speeds
    ]  # fmt: skip
    got = [r.summary for r in batch.run_batch(cfgs)]
    for v, s in zip(speeds, got[:4], strict=True):
        assert s.capture_time is not None and s.rms_distance_error <= 0.10, v
        assert s.torque_sign_changes_per_s <= 2.0, v
    paper = got[4:]
    assert paper[2].rms_distance_error > 0.15 and paper[3].capture_time is None
