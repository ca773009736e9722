"""Summary metrics of a run (summary.json), computed from its trajectory columns."""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from stereotrack.control.errors import wrap_angle
from stereotrack.sim.engine import laws as L
from stereotrack.sim.results import COL, IdentitySummary, PerceptionSummary, RunSummary

CAPTURE_TOLERANCE = 0.2
"""|distance error| [m] within which the target counts as captured."""
CAPTURE_DWELL = 1.0
"""[s] how long a run must stay in the band after entering it for the last time to count as
captured: a robot that never moves, passed in the band by its target in its last rows, has
not captured anyone."""


def dwell_rows(control_rate: float) -> int:
    """:data:`CAPTURE_DWELL` in control steps (at least 1)."""
    return max(1, round(CAPTURE_DWELL * control_rate))


def _rms(a: np.ndarray) -> float | None:
    return float(np.sqrt(np.mean(np.square(a)))) if a.size else None


def capture_index(
    distance_error: np.ndarray, tol: float = CAPTURE_TOLERANCE, min_rows: int = 1
) -> int | None:
    """First row after which |distance error| stays ≤ tol for the rest of the run, if at
    least ``min_rows`` rows follow it (the dwell, :func:`dwell_rows`), or None."""
    outside = np.flatnonzero(~(np.abs(distance_error) <= tol))
    first_inside = int(outside[-1]) + 1 if outside.size else 0
    return first_inside if distance_error.size - first_inside >= max(1, min_rows) else None


def tracking_metrics(
    t: np.ndarray, e_d_true: np.ndarray, e_phi_true: np.ndarray, min_rows: int = 1
) -> dict:
    """Capture time [s] and the errors after it: RMS distance error [m], RMS bearing [deg], and
    the largest |distance error| [m] once the target first came within the capture band.
    The RMS distance error splits as RMS² = mean² + std²: ``mean_distance_error`` (signed: > 0
    the robot lags behind d_d, e.g. the fuzzy distance law's steady-state offset, or a range
    under-estimate) and ``std_distance_error`` (the wobble around it, what noise adds). A bias
    in perceived range shifts the mean either way, so the RMS alone can *fall* when a range
    bias happens to cancel the lag; the std does not.

    ``e_d_true`` is the true distance from the axle midpoint to the human's centre minus d_d;
    ``e_phi_true`` the true bearing error [rad]. ``capture_time`` is the first time after which
    |e_d| stays within :data:`CAPTURE_TOLERANCE` for the rest of the run, provided that is at
    least ``min_rows`` rows (the dwell: :func:`dwell_rows`), so a maximum taken after it could
    never exceed the band; the maximum is taken from the first entry into the band instead, and
    so shows later excursions (a corner, a lost target). Without a capture the RMS figures are
    None; without any entry into the band the maximum is None too.
    """
    inside = np.flatnonzero(np.abs(e_d_true) <= CAPTURE_TOLERANCE)
    max_err = float(np.max(np.abs(e_d_true[inside[0] :]))) if inside.size else None
    k = capture_index(e_d_true, min_rows=min_rows)
    if k is None:
        return {
            "capture_time": None,
            "rms_distance_error": None,
            "rms_bearing_error_deg": None,
            "max_distance_error": max_err,
            "mean_distance_error": None,
            "std_distance_error": None,
        }
    return {
        "capture_time": float(t[k]),
        "rms_distance_error": _rms(e_d_true[k:]),
        "rms_bearing_error_deg": math.degrees(_rms(e_phi_true[k:])),
        "max_distance_error": max_err,
        "mean_distance_error": float(np.mean(e_d_true[k:])),
        "std_distance_error": float(np.std(e_d_true[k:])),
    }


def torque_smoothness(
    tau_r: np.ndarray, tau_l: np.ndarray, k: int | None, control_rate: float
) -> dict:
    """How hard the torques are on a gearbox after capture (from control step ``k``; None
    without a capture): ``torque_sign_changes_per_s`` — the busier wheel's sign changes (a
    product of consecutive torques below 0; a zero is no change) per second after capture —
    and ``torque_rate_rms`` [N·m/s], the RMS over both wheels of the step-to-step change times
    the control rate."""
    if k is None or len(tau_r) - k < 2:
        return {"torque_sign_changes_per_s": None, "torque_rate_rms": None}
    right, left = np.asarray(tau_r[k:], float), np.asarray(tau_l[k:], float)
    seconds = len(right) / control_rate
    flips = max(int(np.sum(w[1:] * w[:-1] < 0)) for w in (right, left))
    d2 = np.concatenate([np.diff(right), np.diff(left)]) ** 2
    return {
        "torque_sign_changes_per_s": flips / seconds,
        "torque_rate_rms": math.sqrt(float(np.mean(d2))) * control_rate,
    }


def perception_metrics(
    est_x: np.ndarray, est_y: np.ndarray, true_x: np.ndarray, true_y: np.ndarray
) -> dict[str, float | None]:
    """Range bias and RMSE [m], bearing RMSE [deg] of valid estimates against ground truth.

    All four arrays hold the robot-frame position at the perception updates with a valid
    estimate.
    """
    if est_x.size == 0:
        return {"range_bias": None, "range_rmse": None, "bearing_rmse_deg": None}
    range_err = np.hypot(est_x, est_y) - np.hypot(true_x, true_y)
    bearing_err = wrap_angle(np.arctan2(est_y, est_x) - np.arctan2(true_y, true_x))
    return {
        "range_bias": float(np.mean(range_err)),
        "range_rmse": _rms(range_err),
        "bearing_rmse_deg": math.degrees(_rms(bearing_err)),
    }


def target_losses(t: np.ndarray, valid: np.ndarray, hold_time: float) -> tuple[int, int]:
    """(lost events, dropped frames) of perception frames at times ``t`` [s]: a loss is the
    target, once seen, unseen for longer than ``hold_time`` (the follower's: a shorter gap it
    bridges by holding the last estimate), counted once per gap; a dropped frame is any frame
    without the target after it was first seen."""
    v = np.asarray(valid, dtype=bool)
    t = np.asarray(t, dtype=float)
    if not v.size:
        return 0, 0
    last_seen = np.maximum.accumulate(np.where(v, t, -np.inf))
    gap = ~v & np.isfinite(last_seen)
    lost = gap & (t - last_seen > hold_time)
    began = lost & ~np.concatenate(([False], lost[:-1]))
    return int(np.count_nonzero(began)), int(np.count_nonzero(gap))


def lost_time(t: np.ndarray, valid: np.ndarray, hold_time: float) -> float:
    """[s] how long the target was lost, from perception frames at times ``t`` [s] (evenly
    spaced, the first at the run's start): the frames without it more than ``hold_time``
    after it was last seen — or after the run began, so a target never seen is lost for the
    whole run but its first ``hold_time`` — times the frame period. The gaps the follower
    bridges by holding its last estimate (dropped frames) cost nothing."""
    v = np.asarray(valid, dtype=bool)
    t = np.asarray(t, dtype=float)
    if v.size < 2:
        return 0.0
    last_seen = np.maximum.accumulate(np.where(v, t, t[0]))
    lost = ~v & (t - last_seen > hold_time)
    return float(np.count_nonzero(lost) * (t[1] - t[0]))


def torque_rms(tau_r: np.ndarray, tau_l: np.ndarray) -> float | None:
    """RMS wheel torque over both wheels [N·m]."""
    return _rms(np.concatenate([tau_r, tau_l]))


def finite_or_none(summary: dict[str, Any]) -> dict[str, Any]:
    """Replace NaN/inf floats (not valid JSON) by None, recursively."""
    out: dict[str, Any] = {}
    for key, value in summary.items():
        if isinstance(value, dict):
            out[key] = finite_or_none(value)
        elif isinstance(value, float) and not math.isfinite(value):
            out[key] = None
        else:
            out[key] = value
    return out


def summarize(
    data: np.ndarray,
    perception_rows: np.ndarray | slice,
    *,
    control_rate: float,
    seed: int,
    world: str,
    perception_mode: str,
    d_d: float,
    wall_time: float,
    interrupted: bool,
    collisions: int | None,
    renderer: str | None,
    hold_time: float,
    identity: IdentitySummary | None = None,
) -> RunSummary:
    """The run's summary from its trajectory (rows in :data:`~.results.COLUMNS` order);
    ``identity`` the people block (None without the people tracker); ``hold_time`` [s] the
    follower's (a gap in the estimates longer than it is a lost event)."""
    col = {name: data[:, i] for name, i in COL.items()}
    dwell = dwell_rows(control_rate)
    tracking = tracking_metrics(col["t"], col["e_d_true"], col["e_phi_true"], dwell)
    seen = data[perception_rows]
    valid = seen[:, COL["est_valid"]] > 0.5
    lost, dropped = target_losses(seen[:, COL["t"]], valid, hold_time)
    summary: dict[str, Any] = dict(
        tracking,
        valid_fraction=float(np.mean(valid)) if valid.size else None,
        lost_events=lost,
        dropped_frames=dropped,
        torque_rms=torque_rms(col["tau_r"], col["tau_l"]),
        **torque_smoothness(
            col["tau_r"],
            col["tau_l"],
            capture_index(col["e_d_true"], min_rows=dwell),
            control_rate,
        ),
        lateral_slip_max=float(np.max(np.abs(col["slip"]))) if len(data) else None,
        collisions=collisions,
        duration=float(col["t"][-1] + 1.0 / control_rate) if len(data) else 0.0,
        seed=seed,
        wall_time=wall_time,
        interrupted=interrupted,
        world=world,
        perception_mode=perception_mode,
        renderer=renderer,
        d_d=d_d,
        perception=None,
    )
    if perception_mode != "ideal":
        ok = seen[valid]
        summary["perception"] = perception_metrics(
            *(ok[:, COL[name]] for name in ("est_x", "est_y", "true_x", "true_y"))
        )
    summary = finite_or_none(summary)
    summary["identity"] = identity
    if summary["perception"] is not None:
        summary["perception"] = PerceptionSummary(**summary["perception"])
    return RunSummary(**summary)


def running_summary(
    acc: np.ndarray,
    *,
    control_rate: float,
    seed: int,
    world: str,
    perception_mode: str,
    d_d: float,
    wall_time: float,
    interrupted: bool,
    collisions: int | None,
    renderer: str | None,
    identity: IdentitySummary | None = None,
) -> RunSummary:
    """The run's summary from its running metrics (:func:`stereotrack.sim.engine.laws.
    metrics_step` and ``metrics_frame``): the figures of :func:`summarize` without the
    trajectory (sums in step order instead of numpy's pairwise sums: the same figures to
    rounding)."""
    steps = int(acc[L.A_STEPS])
    n_after = acc[L.A_N_AFTER]
    k = int(acc[L.A_LAST_OUT]) + 1
    captured = steps > 0 and steps - k >= dwell_rows(control_rate)
    tracking: dict[str, Any] = {
        "capture_time": k / control_rate if captured else None,
        "rms_distance_error": math.sqrt(acc[L.A_SUM_ED2] / n_after) if captured else None,
        "rms_bearing_error_deg": (
            math.degrees(math.sqrt(acc[L.A_SUM_EPHI2] / n_after)) if captured else None
        ),
        "max_distance_error": float(acc[L.A_MAX_IN]) if acc[L.A_FIRST_IN] >= 0 else None,
        "mean_distance_error": acc[L.A_SUM_ED] / n_after if captured else None,
        "std_distance_error": math.sqrt(acc[L.A_M2_ED] / n_after) if captured else None,
    }
    frames = acc[L.A_FRAMES]
    summary: dict[str, Any] = dict(
        tracking,
        valid_fraction=float(acc[L.A_VALID] / frames) if frames else None,
        lost_events=int(acc[L.A_LOST]),
        dropped_frames=int(acc[L.A_DROPPED]),
        torque_rms=math.sqrt(acc[L.A_SUM_TAU2] / (2 * steps)) if steps else None,
        torque_sign_changes_per_s=(
            float(max(acc[L.A_FLIPS_R], acc[L.A_FLIPS_L]) * control_rate / n_after)
            if captured and n_after >= 2
            else None
        ),
        torque_rate_rms=(
            math.sqrt(float(acc[L.A_SUM_DTAU2]) / (2 * (n_after - 1))) * control_rate
            if captured and n_after >= 2
            else None
        ),
        lateral_slip_max=float(acc[L.A_SLIP_MAX]) if steps else None,
        collisions=collisions,
        duration=float((steps - 1) / control_rate + 1.0 / control_rate) if steps else 0.0,
        seed=seed,
        wall_time=wall_time,
        interrupted=interrupted,
        world=world,
        perception_mode=perception_mode,
        renderer=renderer,
        d_d=d_d,
        perception=None,
    )
    if perception_mode != "ideal":
        seen = acc[L.A_N_SEEN]
        summary["perception"] = {
            "range_bias": float(acc[L.A_SUM_RANGE] / seen) if seen else None,
            "range_rmse": math.sqrt(acc[L.A_SUM_RANGE2] / seen) if seen else None,
            "bearing_rmse_deg": (
                math.degrees(math.sqrt(acc[L.A_SUM_BEARING2] / seen)) if seen else None
            ),
        }
    summary = finite_or_none(summary)
    summary["identity"] = identity
    if summary["perception"] is not None:
        summary["perception"] = PerceptionSummary(**summary["perception"])
    return RunSummary(**summary)
