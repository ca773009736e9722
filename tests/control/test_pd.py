"""The PD speed loop (eq. 19–20) against the continuous-time closed loop derived here."""

import math

import numpy as np
import pytest

from stereotrack.control.pd import SpeedController, SpeedLoopParams
from stereotrack.control.robot import RobotParams, body_acceleration
from stereotrack.sim.step import step_response

P, G = RobotParams(), SpeedLoopParams()


def continuous_closed_loop(t, v_ref, omega_ref):
    """Eq. 13 with τ = B̄⁻¹(K_p·e + K_d·ė), e = u_ref − u, u_ref a step at t = 0:
    M̄u̇ + C̄u = K_p·e + K_d·(u̇_ref − u̇). Integrating across t = 0 (u̇_ref = u_ref·δ(t)) gives
    the jump (M̄ + K_d)·u(0⁺) = K_d·u_ref; after it (M̄ + K_d)·u̇ = K_p(u_ref − u) − C̄(ω)·u."""
    from scipy.integrate import solve_ivp

    m_bar = np.diag([P.mass, P.inertia])
    kp, kd = np.diag([G.kpv, G.kpw]), np.diag([G.kdv, G.kdw])
    u_ref = np.array([v_ref, omega_ref])

    def rhs(_t, u):
        md_w = P.mass * P.com_offset * u[1]
        c_bar = np.array([[0.0, -md_w], [md_w, 0.0]])
        return np.linalg.solve(m_bar + kd, kp @ (u_ref - u) - c_bar @ u)

    u0 = np.linalg.solve(m_bar + kd, kd @ u_ref)
    sol = solve_ivp(rhs, (0, t[-1]), u0, t_eval=t, rtol=1e-11, atol=1e-13)
    return sol.y


@pytest.mark.parametrize("control_rate", [100.0, 120.0, 240.0, 1000.0])
def test_v_step_matches_closed_form(control_rate):
    rows = step_response(1.0, 0.0, 2.0, P, G, control_rate, physics_rate=2 * control_rate)
    t, v = rows[:, 0], rows[:, 2]
    kappa = G.kdv / (P.mass + G.kdv)
    expected = 1.0 - (1.0 - kappa) * np.exp(-t * G.kpv / (P.mass + G.kdv))
    after = t > 0.02
    assert np.max(np.abs(v[after] / expected[after] - 1)) < 1e-6
    assert np.max(np.abs(rows[:, 4])) == 0.0


@pytest.mark.parametrize("control_rate", [100.0, 120.0, 1000.0])
def test_coupled_step_matches_continuous_loop(control_rate):
    rows = step_response(1.0, 1.0, 2.0, P, G, control_rate, physics_rate=2 * control_rate)
    t = rows[:, 0]
    v_c, w_c = continuous_closed_loop(t, 1.0, 1.0)
    after = t > 0.02
    assert np.max(np.abs(rows[after, 2] / v_c[after] - 1)) < 0.02
    assert np.max(np.abs(rows[after, 4] / w_c[after] - 1)) < 0.02
    # pole-matched: what remains is the O(h) Coriolis coupling, well inside the 2 % asked for
    assert np.max(np.abs(rows[after, 4] / w_c[after] - 1)) < 5e-3


@pytest.mark.parametrize("dt", [0.001, 0.002, 0.005, 0.01])
def test_naive_discrete_derivative_diverges_but_ours_does_not(dt):
    """Why the law is not (e_k − e_{k−1})/dt: with K_dv/m ≈ 12.5 that loop blows up."""

    def simulate(torque_fn, n=10):
        v = omega = 0.0
        prev = None
        out = []
        for _ in range(n):
            tau_r, tau_l, prev = torque_fn(v, omega, prev)
            a_v, a_w = body_acceleration(v, omega, tau_r, tau_l, P)
            v, omega = v + dt * a_v, omega + dt * a_w
            out.append(v)
            if abs(v) > 1e6:  # diverged; stop before floats overflow
                break
        return np.array(out)

    def naive(v, omega, prev):
        e = np.array([1.0 - v, 0.5 - omega])
        de = np.zeros(2) if prev is None else (e - prev) / dt
        g = np.array([G.kpv, G.kpw]) * e + np.array([G.kdv, G.kdw]) * de
        tau = np.linalg.solve(P.b_matrix(), g)
        return tau[0], tau[1], e

    pd = SpeedController(P, G, period=dt)

    def ours(v, omega, prev):
        return (*pd(1.0, 0.5, v, omega), None)

    assert np.max(np.abs(simulate(naive))) > 10.0
    good = simulate(ours, n=int(1.0 / dt))
    assert np.all(np.abs(good) < 1.0 + 1e-9) and good[-1] > 0.9


@pytest.mark.parametrize(("v_ref", "omega_ref"), [(2.0, 3.0), (-1.0, 0.5), (0.3, -6.0)])
def test_torque_limit_keeps_the_turn_first(v_ref, omega_ref):
    limit = 0.2
    pd = SpeedController(P, SpeedLoopParams(torque_limit=limit), period=1 / 120)
    free = SpeedController(P, G, period=1 / 120)
    tr, tl = pd(v_ref, omega_ref, 0.0, 0.0)
    fr, fl = free(v_ref, omega_ref, 0.0, 0.0)
    assert max(abs(tr), abs(tl)) == pytest.approx(limit)
    diff, free_diff = tr - tl, fr - fl
    if abs(free_diff) / 2 <= limit:
        assert diff == pytest.approx(free_diff)  # the turning moment is untouched
    else:
        assert tr + tl == pytest.approx(0.0) and np.sign(diff) == np.sign(free_diff)
    assert np.sign(tr + tl) in (0.0, np.sign(fr + fl))


def test_nan_never_reaches_a_torque():
    pd = SpeedController(P, G, period=1 / 120)
    with pytest.raises(ValueError, match="non-finite"):
        pd(math.nan, 0.0, 0.0, 0.0)
