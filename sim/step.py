"""Step response of the PD speed loop (the paper's Fig. 6), in the model world."""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from stereotrack.control.pd import SpeedController, SpeedLoopParams, closed_loop_time_constants
from stereotrack.control.robot import RobotParams, body_velocity
from stereotrack.sim.config.schema import RatesConfig
from stereotrack.sim.worlds.model import ModelWorld
from stereotrack.sim.worlds.targets import CirclePath

STEP_COLUMNS = ("t", "v_ref", "v", "omega_ref", "omega", "tau_r", "tau_l")


@dataclass(frozen=True)
class StepMetrics:
    """Rise time (10–90 %) [s], overshoot [% of the step], settling time (2 % band) [s]."""

    rise_time: float | None
    overshoot: float
    settling_time: float | None


@dataclass(frozen=True)
class StepCase:
    """One step response to show: a label, the torque limit it ran with (None: the paper's
    unlimited loop), its rows of STEP_COLUMNS and the metrics of v and ω (a channel not
    stepped has none)."""

    label: str
    torque_limit: float | None
    rows: np.ndarray
    metrics: dict[str, StepMetrics]


VIEW_FACTOR = 2.0
"""The step plot's time axis ends at this multiple of the slowest settling time shown."""
VIEW_MIN = 0.05
"""[s] the shortest time axis (a few control periods, for a loop that settles at once)."""


def view_end(settling_times: list[float | None], duration: float) -> float:
    """Where the step plot's time axis ends: VIEW_FACTOR × the slowest settling time (so the
    response fills the plot instead of a corner of it), at most the simulated duration, and
    the whole duration if a response never settles."""
    if not settling_times or any(s is None for s in settling_times):
        return duration
    slowest = max(float(s) for s in settling_times if s is not None)
    return min(duration, max(VIEW_FACTOR * slowest, VIEW_MIN))


def step_response(
    v_ref: float = 1.0,
    omega_ref: float = 1.0,
    duration: float = 2.0,
    robot: RobotParams | None = None,
    gains: SpeedLoopParams | None = None,
    control_rate: float | None = None,
    physics_rate: float | None = None,
) -> np.ndarray:
    """Both references stepped at t = 0 from rest; rows of STEP_COLUMNS at the control rate
    (the torque limit is the gains'). Each row holds the state at the start of a control
    period and the torques applied over it.
    """
    robot = robot or RobotParams()
    rates = RatesConfig()  # the scenario defaults for the rates not given
    control_rate = control_rate or rates.control
    physics_rate = physics_rate or rates.physics
    pd = SpeedController(robot, gains or SpeedLoopParams(), period=1.0 / control_rate)
    world = ModelWorld(robot, CirclePath(), (0.0, 0.0, 0.0), physics_rate)  # no one to follow
    substeps = round(physics_rate / control_rate)
    n = round(duration * control_rate) + 1
    rows = np.empty((n, len(STEP_COLUMNS)))
    for k in range(n):
        v, omega = body_velocity(*world.wheel_rates(), robot)
        tau_r, tau_l = pd(v_ref, omega_ref, v, omega)
        rows[k] = (k / control_rate, v_ref, v, omega_ref, omega, tau_r, tau_l)
        world.apply_torques(tau_r, tau_l)
        world.step(substeps)
    return rows


def step_metrics(t: np.ndarray, y: np.ndarray, final: float) -> StepMetrics:
    """Rise, overshoot and settling of a response ``y`` toward ``final`` (≠ 0)."""
    if final == 0:
        raise ValueError("step metrics need a non-zero step")
    s = np.asarray(y, dtype=float) / final

    def crossing(level: float) -> float | None:
        above = np.flatnonzero(s >= level)
        if above.size == 0:
            return None
        i = int(above[0])
        if i == 0:
            return float(t[0])
        return float(np.interp(level, [s[i - 1], s[i]], [t[i - 1], t[i]]))

    t10, t90 = crossing(0.1), crossing(0.9)
    rise = t90 - t10 if t10 is not None and t90 is not None else None
    overshoot = max(0.0, float(np.max(s)) - 1.0) * 100.0
    outside = np.flatnonzero(np.abs(s - 1.0) > 0.02)
    if outside.size == 0:
        settling = float(t[0])
    elif outside[-1] + 1 < len(s):
        settling = float(t[outside[-1] + 1])
    else:
        settling = None
    return StepMetrics(rise, overshoot, settling)


def analytic_metrics(robot: RobotParams, gains: SpeedLoopParams) -> dict[str, StepMetrics]:
    """Closed-form metrics of the continuous loop, y(t) = 1 − (1 − κ)·e^{−t/T}: it starts at κ,
    so the 10 % level is passed at once, 90 % at T·ln(10(1 − κ)) (0 if κ ≥ 0.9), the 2 % band
    reached at T·ln(50(1 − κ)); no overshoot. (The Coriolis coupling is ignored; it shifts v and
    ω by < 0.1 %.)"""
    t_v, t_w = closed_loop_time_constants(robot, gains)
    kappa_v = gains.kdv / (robot.mass + gains.kdv)
    kappa_w = gains.kdw / (robot.inertia + gains.kdw)
    return {
        name: StepMetrics(
            max(0.0, tc * math.log(10.0 * (1.0 - kappa))),
            0.0,
            max(0.0, tc * math.log(50.0 * (1.0 - kappa))),
        )
        for name, tc, kappa in (("v", t_v, kappa_v), ("omega", t_w, kappa_w))
    }


def continuous_response(
    t: np.ndarray,
    v_ref: float,
    omega_ref: float,
    robot: RobotParams | None = None,
    gains: SpeedLoopParams | None = None,
) -> tuple[np.ndarray, np.ndarray]:
    """(v, ω) at times ``t`` of the continuous closed loop eq. 13 + eq. 19–20, references stepped
    at t = 0 from rest. The step's derivative (an impulse) moves (v, ω) at once to
    (κ_v·v_ref, κ_ω·ω_ref), κ = K_d/(M + K_d); after that, with the references constant,

        (m + K_dv)·v̇ = K_pv·(v_ref − v) + m·d·ω²,   (I + K_dω)·ω̇ = K_pω·(ω_ref − ω) − m·d·ω·v,

    integrated to 1e-10 relative tolerance (scipy's DOP853)."""
    from scipy.integrate import solve_ivp  # scipy.integrate is slow to import

    robot = robot or RobotParams()
    gains = gains or SpeedLoopParams()
    m, inertia, md = robot.mass, robot.inertia, robot.mass * robot.com_offset

    def rhs(_t, u):
        v, w = u
        return (
            (gains.kpv * (v_ref - v) + md * w * w) / (m + gains.kdv),
            (gains.kpw * (omega_ref - w) - md * w * v) / (inertia + gains.kdw),
        )

    t = np.asarray(t, dtype=float)
    u0 = (gains.kdv / (m + gains.kdv) * v_ref, gains.kdw / (inertia + gains.kdw) * omega_ref)
    sol = solve_ivp(rhs, (0.0, float(t[-1])), u0, method="DOP853", t_eval=t, rtol=1e-10, atol=1e-12)
    return sol.y[0], sol.y[1]
