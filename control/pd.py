"""The paper's low-level multivariable PD speed regulator (eq. 19–20), discretised so that the
sampled loop reproduces the continuous-time closed loop.

How eq. 19 is read: as printed it multiplies diag(g₁, g₂) by [e_v, e_ω]ᵀ, which would apply the
errors twice (g₁ already contains K_pv·e_v). We read it as the standard form

    τ = [τ_R, τ_L]ᵀ = B̄⁻¹ [g₁, g₂]ᵀ,  g₁ = K_pv·e_v + K_dv·ė_v,  g₂ = K_pω·e_ω + K_dω·ė_ω  (19–20)

with e_v = v_ref − v and e_ω = ω_ref − ω, so g₁ is a force [N] and g₂ a moment [N·m].

Why not the obvious discrete derivative: (e_k − e_{k−1})/h with these gains is unstable at any
h from 1 to 10 ms. Each step the derivative term reacts to the velocity change it caused itself,
with gain K_dv/m ≈ 12.5 > 1, so the error flips sign and grows every sample. In continuous time
there is no such problem: the derivative term is part of an algebraic loop with the plant.
With ė_v = v̇_ref − v̇ and eq. 13 (m·v̇ = g₁ + m·d·ω²) the loop closes as

    (m + K_dv)·v̇ = K_pv·e_v + K_dv·v̇_ref + m·d·ω²,
    (I + K_dω)·ω̇ = K_pω·e_ω + K_dω·ω̇_ref − m·d·ω·v.

Each channel is first order with time constant T_v = (m + K_dv)/K_pv ≈ 0.223 s and
T_ω = (I + K_dω)/K_pω ≈ 0.155 s, plus a direct feed-through of the reference: a step Δ in v_ref
moves v at once by κ_v·Δ, κ_v = K_dv/(m + K_dv) ≈ 0.93 (κ_ω = K_dω/(I + K_dω) ≈ 0.996), so the
step response is v(t) = v_ref·(1 − (1 − κ_v)·e^{−t/T_v}). That feed-through is what makes the
paper's gains good: the speed loop is almost transparent to the fuzzy controllers above it.

This module solves the algebraic loop in closed form and discretises it exactly: over each
control period h (torque held) it commands the acceleration that takes the velocity to the
continuous closed loop's value at the end of the period, v(h) = v_∞ − (v_∞ − v⁺)·e^{−h/T_v},
where v⁺ = v + κ_v·Δv_ref is the velocity just after the reference change Δv_ref since the last
call and v_∞ = v_ref + T_v·m·d·ω²/(m + K_dv) absorbs the Coriolis coupling; the torque comes
from the nominal model (eq. 13–14). The sampled loop therefore equals the continuous one at every
sample after the first (the continuous jump is spread over one period instead of an impulse), to
O(h) in the small coupling terms. The controller remembers the last references; it starts from
(0, 0), the reference of a robot at rest."""

from __future__ import annotations

import math
from typing import NamedTuple

from pydantic import Field, StrictFloat
from pydantic.dataclasses import dataclass

from stereotrack.control.params import PARAMS
from stereotrack.control.robot import RobotParams


@dataclass(frozen=True, config=PARAMS)
class SpeedLoopParams:
    """The PD speed loop's parameters (in section ``[controller]``): the gains of eq. 20, which
    the paper found by particle swarm optimisation (Section 4), and an optional torque limit.

    ``torque_limit`` bounds |τ| per wheel; turning has priority: the wheels' common (forward)
    torque is cut first and the differential (turning) part only if it alone exceeds the bound.
    Scaling both together instead lets a hard brake starve the turn, and a follower then swings
    wide at every corner. Unset (the paper's case): no limit.

    ``reference_tau`` smooths the references at the control rate before the law sees them: two
    first-order lags of τ/2 each (critically damped, no overshoot, a delay of τ). The
    high-level controllers update (v_ref, ω_ref) once per camera frame; fed as steps, every
    step is a torque kick through the law's derivative part, and with a steady torque near 0
    the wheels' torques change sign at the frame rate. Smoothed, they follow the trend."""

    kpv: StrictFloat = Field(218.0, gt=0, description="[N·s/m] K_pv, force per speed error")
    kdv: StrictFloat = Field(45.0, ge=0, description="[N·s²/m] K_dv")
    kpw: StrictFloat = Field(181.0, gt=0, description="[N·m·s/rad] K_pω")
    kdw: StrictFloat = Field(28.0, ge=0, description="[N·m·s²/rad] K_dω")
    torque_limit: StrictFloat | None = Field(None, gt=0, description="[N·m] |τ| per wheel")
    reference_tau: StrictFloat = Field(
        0.0, ge=0, le=5, description="[s] smoothing of the references (0: none, the paper's)"
    )


def closed_loop_time_constants(robot: RobotParams, gains: SpeedLoopParams) -> tuple[float, float]:
    """Continuous closed-loop time constants (T_v, T_ω) [s] of eq. 13 with eq. 19–20."""
    return (robot.mass + gains.kdv) / gains.kpv, (robot.inertia + gains.kdw) / gains.kpw


class Discretisation(NamedTuple):
    """The constants of the discretised law for one robot, gains and control period (what
    :class:`SpeedController` applies each period; compiled copies of the law take them too)."""

    kappa_v: float  # [-] K_dv/(m + K_dv): the feed-through of a v_ref step
    kappa_w: float  # [-] K_dω/(I + K_dω)
    cv: float  # [s] v_∞ shift per ω²
    cw: float  # [s/m] ω_∞ shift per ω·v
    decay_v: float  # [-] e^(−h/T_v)
    decay_w: float  # [-] e^(−h/T_ω)
    inv_h: float  # [1/s] 1/h
    m: float  # [kg]
    inertia: float  # [kg·m²]
    md: float  # [kg·m] m·d
    half_r: float  # [m] r/2
    inv_rc: float  # [1/m] 1/r_c
    ref_alpha: float  # [-] 1 − e^(−h/(τ/2)) of the references' smoothing (0: none)


def discretise(robot: RobotParams, gains: SpeedLoopParams, period: float) -> Discretisation:
    """The law's constants over a control period h = ``period`` [s] (module docstring)."""
    if not (math.isfinite(period) and period > 0):
        raise ValueError(f"control period must be positive, got {period!r}")
    t_v, t_w = closed_loop_time_constants(robot, gains)
    m, md = robot.mass, robot.mass * robot.com_offset
    return Discretisation(
        kappa_v=gains.kdv / (m + gains.kdv),
        kappa_w=gains.kdw / (robot.inertia + gains.kdw),
        cv=t_v * md / (m + gains.kdv),
        cw=t_w * md / (robot.inertia + gains.kdw),
        decay_v=math.exp(-period / t_v),
        decay_w=math.exp(-period / t_w),
        inv_h=1.0 / period,
        m=m,
        inertia=robot.inertia,
        md=md,
        half_r=robot.wheel_radius / 2.0,
        inv_rc=1.0 / robot.half_axle,
        ref_alpha=-math.expm1(-2.0 * period / gains.reference_tau) if gains.reference_tau else 0.0,
    )


class SpeedController:
    """Eq. 19–20: (v_ref, ω_ref, measured v, ω) → wheel torques (τ_R, τ_L) [N·m].

    Call it once per control period; it keeps the previous references (for ė's reference part).

    Args:
        robot: the nominal model the law inverts (M̄, C̄, B̄ of eq. 14).
        params: K_pv, K_dv, K_pω, K_dω of eq. 20 and the torque limit.
        period: control period h [s] over which the torque is held.
    """

    def __init__(self, robot: RobotParams, params: SpeedLoopParams, period: float) -> None:
        k = discretise(robot, params, period)
        gains, torque_limit = params, params.torque_limit
        self.robot, self.gains, self.period, self.torque_limit = robot, gains, period, torque_limit
        self.constants = k
        self._m, self._inertia, self._md = k.m, k.inertia, k.md
        self._inv_h, self._decay_v, self._decay_w = k.inv_h, k.decay_v, k.decay_w
        self._kappa_v, self._kappa_w, self._cv, self._cw = k.kappa_v, k.kappa_w, k.cv, k.cw
        self._half_r, self._inv_rc = k.half_r, k.inv_rc
        self._alpha = k.ref_alpha
        self.reset()

    def reset(self) -> None:
        """Forget the previous references (back to a robot at rest: (0, 0))."""
        self._prev_v_ref = self._prev_omega_ref = 0.0
        self._v1 = self._v2 = self._w1 = self._w2 = 0.0  # the smoothing's two stages

    def __call__(self, v_ref: float, omega_ref: float, v: float, omega: float) -> tuple:
        if not (
            math.isfinite(v_ref)
            and math.isfinite(omega_ref)
            and math.isfinite(v)
            and math.isfinite(omega)
        ):
            raise ValueError(
                f"speed controller got a non-finite input (v_ref={v_ref}, omega_ref={omega_ref}, "
                f"v={v}, omega={omega}); refusing to produce a torque"
            )
        if self._alpha:
            a = self._alpha
            self._v1 += a * (v_ref - self._v1)
            self._v2 += a * (self._v1 - self._v2)
            self._w1 += a * (omega_ref - self._w1)
            self._w2 += a * (self._w1 - self._w2)
            v_ref, omega_ref = self._v2, self._w2
        v_plus = v + self._kappa_v * (v_ref - self._prev_v_ref)
        w_plus = omega + self._kappa_w * (omega_ref - self._prev_omega_ref)
        self._prev_v_ref, self._prev_omega_ref = v_ref, omega_ref
        v_inf = v_ref + self._cv * omega * omega
        w_inf = omega_ref - self._cw * omega * v
        v_dot = (v_inf - (v_inf - v_plus) * self._decay_v - v) * self._inv_h
        omega_dot = (w_inf - (w_inf - w_plus) * self._decay_w - omega) * self._inv_h
        # Invert eq. 13: B̄τ = M̄u̇ + C̄u, i.e. g₁ = m·v̇ − m·d·ω², g₂ = I·ω̇ + m·d·ω·v.
        g1 = self._m * v_dot - self._md * omega * omega
        g2 = self._inertia * omega_dot + self._md * omega * v
        tau_r = self._half_r * (g1 + g2 * self._inv_rc)
        tau_l = self._half_r * (g1 - g2 * self._inv_rc)
        limit = self.torque_limit
        if limit is not None and max(abs(tau_r), abs(tau_l)) > limit:
            common, diff = 0.5 * (tau_r + tau_l), 0.5 * (tau_r - tau_l)
            diff = max(-limit, min(limit, diff))
            room = limit - abs(diff)
            common = max(-room, min(room, common))
            tau_r, tau_l = common + diff, common - diff
        return tau_r, tau_l
