"""The control laws and the model world's equations as compiled per-lane functions, written once.

Each law works on one lane's rows of two float64 arrays: ``p`` (the lane's parameters, laid out
by the ``P_*`` indices below, packed by :mod:`.lanes`) and ``s`` (its state, ``S_*``). The
model-world kernel (:mod:`.kernel`) calls them for every lane of a batch; the general Python
loop (:mod:`stereotrack.sim.runner`, e.g. in the PyBullet world) calls the same functions with a
single lane through :mod:`.single`. The reference implementations they follow, operation by
operation, are the pure-Python ones in :mod:`stereotrack.control` (eq. 1–2 odometry, eq. 15–18
follower, eq. 19–20 PD law), :mod:`stereotrack.perception` (the analytic stereo error model,
drops, latency, the field of view and the crossing occluder) and the model world's RK4 of eq. 4
and eq. 13 (its reference is kept in the tests).

Compiled with numba (``cache=True``, no ``fastmath``: IEEE operations in the written order; the
transcendental functions are the C library's, as CPython's ``math`` module uses them, except
``hypot``, which CPython computes with its own algorithm).
"""

from __future__ import annotations

import math

from numba import njit

from stereotrack.sim.engine.layout import (
    A_FIRST_IN,
    A_FRAMES,
    A_LAST_OUT,
    A_LOST,
    A_M2_ED,
    A_MAX_IN,
    A_MEAN_ED,
    A_N_AFTER,
    A_N_SEEN,
    A_PREV_VALID,
    A_SLIP_MAX,
    A_STEPS,
    A_SUM_BEARING2,
    A_SUM_ED,
    A_SUM_ED2,
    A_SUM_EPHI2,
    A_SUM_RANGE,
    A_SUM_RANGE2,
    A_SUM_TAU2,
    A_VALID,
    BAD_INPUT,
    MODE_HOLD,
    MODE_SEARCH,
    MODE_TRACK,
    OK,
    P_CROSS,
    P_CROSS_FIRST,
    P_CROSS_HALF,
    P_CROSS_PERIOD,
    P_CV,
    P_CW,
    P_D_D,
    P_DECAY_V,
    P_DECAY_W,
    P_DROP_ENTER,
    P_DROP_P,
    P_DROP_STAY,
    P_FB,
    P_FOCAL,
    P_FOV,
    P_H,
    P_HALF_FOV,
    P_HALF_R,
    P_HOLD,
    P_INV_DT,
    P_INV_I,
    P_INV_M,
    P_INV_RC,
    P_K_OMEGA,
    P_KAPPA_V,
    P_KAPPA_W,
    P_LATENCY,
    P_LIMIT,
    P_NOISY,
    P_OFFSET,
    P_PD_CV,
    P_PD_CW,
    P_PD_I,
    P_PD_M,
    P_PD_MD,
    P_PHI_D,
    P_R,
    P_RC,
    P_SCALE_FB,
    P_SEARCH,
    P_SIGMA_D,
    P_SIGMA_U,
    S_BAD,
    S_E_D,
    S_E_PHI,
    S_EST_X,
    S_EST_Y,
    S_FORCE,
    S_FRAME,
    S_HEAD,
    S_HELD_X,
    S_HELD_Y,
    S_LAST_EPHI,
    S_LAST_SEEN,
    S_MODE,
    S_MOMENT,
    S_OCOS,
    S_OSIN,
    S_OTH,
    S_OX,
    S_OY,
    S_PREV_VREF,
    S_PREV_WREF,
    S_TAIL,
    S_TH,
    S_TURN,
    S_UNIFORM,
    S_USED,
    S_V,
    S_V_REF,
    S_VALID,
    S_W,
    S_W_REF,
    S_X,
    S_Y,
    TWO_PI,
)


# ---------------------------------------------------------------- eq. 15–16
@njit(cache=True)
def tracking_errors(x, y, d_d, phi_d):
    """Eq. 15–16 (:func:`stereotrack.control.errors.tracking_errors`): (e_d [m], e_φ [rad,
    positive = target to the right]) of a robot-frame point (x, y)."""
    e_d = math.hypot(x, y) - d_d
    e_phi = (-math.atan2(y, x) - phi_d + math.pi) % TWO_PI - math.pi
    return e_d, e_phi


@njit(cache=True)
def to_robot_frame(px, py, x, y, c, s):
    """A world point in the frame of a robot at (x, y) with heading cos c, sin s."""
    dx, dy = px - x, py - y
    return c * dx + s * dy, -s * dx + c * dy


# ---------------------------------------------------------------- the fuzzy table (eq. 17–18)
@njit(cache=True)
def table(kx, ky, ks, x):
    """The fast path of a fuzzy controller (:meth:`.LookupTable.scalar_function`): the end
    values outside the knots, else ``slope_j·(x − x_j) + y_j`` at the last knot x_j ≤ x.
    ``x`` must not be NaN (the callers check)."""
    n = kx.shape[0]
    if x <= kx[0]:
        return ky[0]
    if x >= kx[n - 1]:
        return ky[n - 1]
    lo, hi = 0, n
    while lo < hi:  # bisect_right
        mid = (lo + hi) >> 1
        if x < kx[mid]:
            hi = mid
        else:
            lo = mid + 1
    j = lo - 1
    xj = kx[j]
    if x == xj:
        return ky[j]
    return ks[j] * (x - xj) + ky[j]


# ---------------------------------------------------------------- eq. 19–20
@njit(cache=True)
def pd_torques(p, s, v_ref, omega_ref, v, omega):
    """The PD speed loop (:class:`stereotrack.control.pd.SpeedController`): (status, τ_R, τ_L);
    status :data:`BAD_INPUT` (and no torque) for a non-finite input."""
    if not (
        math.isfinite(v_ref) and math.isfinite(omega_ref) and math.isfinite(v)
        and math.isfinite(omega)
    ):  # fmt: skip
        return BAD_INPUT, 0.0, 0.0
    v_plus = v + p[P_KAPPA_V] * (v_ref - s[S_PREV_VREF])
    w_plus = omega + p[P_KAPPA_W] * (omega_ref - s[S_PREV_WREF])
    s[S_PREV_VREF] = v_ref
    s[S_PREV_WREF] = omega_ref
    v_inf = v_ref + p[P_PD_CV] * omega * omega
    w_inf = omega_ref - p[P_PD_CW] * omega * v
    v_dot = (v_inf - (v_inf - v_plus) * p[P_DECAY_V] - v) * p[P_INV_DT]
    omega_dot = (w_inf - (w_inf - w_plus) * p[P_DECAY_W] - omega) * p[P_INV_DT]
    md = p[P_PD_MD]
    g1 = p[P_PD_M] * v_dot - md * omega * omega
    g2 = p[P_PD_I] * omega_dot + md * omega * v
    half_r, inv_rc = p[P_HALF_R], p[P_INV_RC]
    tau_r = half_r * (g1 + g2 * inv_rc)
    tau_l = half_r * (g1 - g2 * inv_rc)
    limit = p[P_LIMIT]
    if max(abs(tau_r), abs(tau_l)) > limit:
        common, diff = 0.5 * (tau_r + tau_l), 0.5 * (tau_r - tau_l)
        diff = max(-limit, min(limit, diff))
        room = limit - abs(diff)
        common = max(-room, min(room, common))
        tau_r, tau_l = common + diff, common - diff
    return OK, tau_r, tau_l


# ---------------------------------------------------------------- eq. 4 + eq. 13 (model world)
@njit(cache=True)
def apply_torques(p, s, tau_r, tau_l):
    """Hold wheel torques (``ModelWorld.apply_torques``); False for a non-finite torque."""
    if not (math.isfinite(tau_r) and math.isfinite(tau_l)):
        return False
    r = p[P_R]
    s[S_FORCE] = (tau_r + tau_l) / r
    s[S_MOMENT] = p[P_RC] * (tau_r - tau_l) / r
    return True


@njit(cache=True)
def sincos_small(d):
    """(sin d, cos d) by their Taylor series for |d| ≤ 0.5 (truncation below 1e-16 relative),
    the C library beyond: the small rotations between RK4 stages cost a few multiplications
    instead of a library call each."""
    if abs(d) > 0.5:
        return math.sin(d), math.cos(d)
    d2 = d * d
    sn = d * (
        1.0
        + d2
        * (
            -1.0 / 6.0
            + d2
            * (
                1.0 / 120.0
                + d2
                * (
                    -1.0 / 5040.0
                    + d2 * (1.0 / 362880.0 + d2 * (-1.0 / 39916800.0 + d2 / 6227020800.0))
                )
            )
        )
    )
    cs = 1.0 + d2 * (
        -0.5
        + d2
        * (
            1.0 / 24.0
            + d2
            * (
                -1.0 / 720.0
                + d2
                * (
                    1.0 / 40320.0
                    + d2 * (-1.0 / 3628800.0 + d2 * (1.0 / 479001600.0 - d2 / 87178291200.0))
                )
            )
        )
    )
    return sn, cs


@njit(cache=True)
def rk4(p, s, n, c, sn):
    """Advance n physics steps: classical RK4 on eq. 4 and eq. 13 with the torques held.

    ``c``, ``sn``: cos θ and sin θ of the current heading (the C library's, as the caller
    computed them). The headings of the later stages and substeps differ from it by small
    angles; their cos and sin come from rotating (c, sn) by those angles (:func:`sincos_small`)
    — within an ulp or two of the library's values, not always the same bits."""
    h = p[P_H]
    h2 = 0.5 * h
    h6 = h / 6.0
    f_m, moment_i = s[S_FORCE] * p[P_INV_M], s[S_MOMENT] * p[P_INV_I]
    cv, cw = p[P_CV], p[P_CW]
    x, y, th, v, w = s[S_X], s[S_Y], s[S_TH], s[S_V], s[S_W]
    c1, s1 = c, sn
    for _ in range(n):
        a1, b1 = f_m + cv * w * w, moment_i - cw * w * v
        v2, w2 = v + h2 * a1, w + h2 * b1
        sd, cd = sincos_small(h2 * w)
        c2, s2 = c1 * cd - s1 * sd, s1 * cd + c1 * sd
        a2, b2 = f_m + cv * w2 * w2, moment_i - cw * w2 * v2
        v3, w3 = v + h2 * a2, w + h2 * b2
        sd, cd = sincos_small(h2 * w2)
        c3, s3 = c1 * cd - s1 * sd, s1 * cd + c1 * sd
        a3, b3 = f_m + cv * w3 * w3, moment_i - cw * w3 * v3
        v4, w4 = v + h * a3, w + h * b3
        sd, cd = sincos_small(h * w3)
        c4, s4 = c1 * cd - s1 * sd, s1 * cd + c1 * sd
        a4, b4 = f_m + cv * w4 * w4, moment_i - cw * w4 * v4
        x += h6 * (v * c1 + 2.0 * (v2 * c2 + v3 * c3) + v4 * c4)
        y += h6 * (v * s1 + 2.0 * (v2 * s2 + v3 * s3) + v4 * s4)
        dth = h6 * (w + 2.0 * (w2 + w3) + w4)
        th += dth
        v += h6 * (a1 + 2.0 * (a2 + a3) + a4)
        w += h6 * (b1 + 2.0 * (b2 + b3) + b4)
        sd, cd = sincos_small(dth)
        c1, s1 = c1 * cd - s1 * sd, s1 * cd + c1 * sd
    s[S_X], s[S_Y], s[S_TH], s[S_V], s[S_W] = x, y, th, v, w


@njit(cache=True)
def rk4_steps(p, s, n):
    """:func:`rk4` from the state's own heading (the model world's ``step``)."""
    th = s[S_TH]
    rk4(p, s, n, math.cos(th), math.sin(th))


# ---------------------------------------------------------------- eq. 1–2, odometry
@njit(cache=True)
def measured_velocity(p, s):
    """What the wheel encoders report, through eq. 1–2: (φ̇_R, φ̇_L, v, ω) of the state."""
    r, rc = p[P_R], p[P_RC]
    v, w = s[S_V], s[S_W]
    phi_r, phi_l = (v + rc * w) / r, (v - rc * w) / r
    return phi_r, phi_l, r * (phi_r + phi_l) * 0.5, p[P_K_OMEGA] * (phi_r - phi_l)


@njit(cache=True)
def odometry(p, s, phi_r, phi_l, dt):
    """Dead reckoning over dt [s] (:class:`stereotrack.control.robot.Odometry`): the arc of
    (v, ω) from the wheel rates."""
    v = p[P_R] * (phi_r + phi_l) / 2.0
    omega = p[P_K_OMEGA] * (phi_r - phi_l)
    dth = omega * dt
    th = s[S_OTH]
    if abs(dth) < 1e-9:
        s[S_OX] += v * dt * math.cos(th + 0.5 * dth)
        s[S_OY] += v * dt * math.sin(th + 0.5 * dth)
        th_new = th + dth
        s[S_OCOS], s[S_OSIN] = math.cos(th_new), math.sin(th_new)
    else:
        radius = v / omega
        th_new = th + dth
        c_new, s_new = math.cos(th_new), math.sin(th_new)
        s[S_OX] += radius * (s_new - s[S_OSIN])
        s[S_OY] -= radius * (c_new - s[S_OCOS])
        s[S_OCOS], s[S_OSIN] = c_new, s_new
    s[S_OTH] = th_new


# ---------------------------------------------------------------- perception and its faults
@njit(cache=True)
def perceive(p, s, xr, yr, t_world, normals, uniforms, ring):
    """One camera frame of analytic perception: the stereo error model (or the truth), the
    field of view and the crossing occluder (which hide the target but never skip the model's
    draws), then frame drops and latency; the estimate goes to ``s[S_EST_*]``.

    ``normals`` and ``uniforms`` are the lane's pre-drawn numbers for this block, consumed from
    ``s[S_USED]`` and ``s[S_UNIFORM]``; ``ring`` (3 × (latency + 1)) holds the frames in flight.
    """
    ex, ey, ok = xr, yr, True
    if p[P_NOISY] != 0.0:  # NoisyPerception
        if xr <= 0.0:
            ex, ey, ok = math.nan, math.nan, False
        else:
            u = int(s[S_USED])
            n_d, n_u = normals[u], normals[u + 1]
            s[S_USED] = u + 2
            disparity = p[P_SCALE_FB] / xr + p[P_OFFSET] + p[P_SIGMA_D] * n_d
            if disparity <= 0.0:
                ex, ey, ok = math.nan, math.nan, False
            else:
                f = p[P_FOCAL]
                z = p[P_FB] / disparity
                col = -f * yr / xr + p[P_SIGMA_U] * n_u
                ex, ey = z, -col * z / f
    if p[P_FOV] != 0.0 and not (xr > 0.0 and abs(math.atan2(yr, xr)) <= p[P_HALF_FOV]):
        ex, ey, ok = math.nan, math.nan, False
    if p[P_CROSS] != 0.0:  # CrossingSchedule.occluded on the world's clock
        first, period = p[P_CROSS_FIRST], p[P_CROSS_PERIOD]
        k = max(0.0, _round_half_even((t_world - first) / period))
        if abs(t_world - (first + k * period)) <= p[P_CROSS_HALF]:
            ex, ey, ok = math.nan, math.nan, False
    if p[P_DROP_P] > 0.0:  # FrameDrops
        j = int(s[S_UNIFORM])
        u01 = uniforms[j]
        s[S_UNIFORM] = j + 1
        if p[P_DROP_STAY] == 0.0 or s[S_BAD] < 0.0:
            bad = u01 < p[P_DROP_P]
        else:
            bad = u01 < (p[P_DROP_STAY] if s[S_BAD] > 0.0 else p[P_DROP_ENTER])
        s[S_BAD] = 1.0 if bad else 0.0
        if bad:
            ex, ey, ok = math.nan, math.nan, False
    frame = int(s[S_FRAME])
    n_late = int(p[P_LATENCY])
    if n_late > 0:  # Latency
        size = n_late + 1
        slot = frame % size
        ring[0, slot], ring[1, slot], ring[2, slot] = ex, ey, 1.0 if ok else 0.0
        if frame >= n_late:
            src = (frame - n_late) % size
            ex, ey, ok = ring[0, src], ring[1, src], ring[2, src] > 0.0
        else:
            ex, ey, ok = math.nan, math.nan, False
    s[S_FRAME] = frame + 1
    s[S_EST_X], s[S_EST_Y], s[S_VALID] = ex, ey, 1.0 if ok else 0.0


@njit(cache=True)
def _round_half_even(x):
    """Python's ``round(x)`` of a float (ties to even), as a float."""
    r = math.floor(x)
    d = x - r
    if d > 0.5 or (d == 0.5 and r % 2.0 != 0.0):
        r += 1.0
    return r


# ---------------------------------------------------------------- eq. 15–18 and the lost target
@njit(cache=True)
def follower(p, s, hist, t, x, y, valid, ox, oy, oc, os_, dx, dy, ds, ax, ay, as_):
    """One perception result (:class:`stereotrack.control.follower.TargetFollower`): track with
    a valid estimate, hold the last one (kept in the odometry frame) for ``hold_time``, then
    search toward where the target went. Updates ``s[S_MODE …]``; returns the status
    (:data:`BAD_INPUT` where the reference raises on a NaN fuzzy input).

    (ox, oy) is the odometry position and (oc, os_) the cos/sin of its heading; ``hist`` (3 × cap)
    the ring of sightings (t, x, y) of the last second; (dx, dy, ds) and (ax, ay, as_) the
    distance and angle controllers' tables (knots, values, slopes)."""
    if valid and math.isfinite(x) and math.isfinite(y):
        s[S_MODE] = MODE_TRACK
        s[S_LAST_SEEN] = t
        hx = ox + oc * x - os_ * y
        hy = oy + os_ * x + oc * y
        s[S_HELD_X], s[S_HELD_Y] = hx, hy
        status = _steer(p, s, x, y, dx, dy, ds, ax, ay, as_)
        # _remember: the sightings of the last second decide which way a search would turn
        cap = hist.shape[1]
        tail = int(s[S_TAIL])
        hist[0, tail % cap], hist[1, tail % cap], hist[2, tail % cap] = t, hx, hy
        tail += 1
        head = int(s[S_HEAD])
        old = t - 1.0
        while hist[0, head % cap] < old:
            head += 1
        s[S_HEAD], s[S_TAIL] = head, tail
        x0, y0 = hist[1, head % cap], hist[2, head % cap]
        rx, ry = hx - ox, hy - oy
        cross = rx * (hy - y0) - ry * (hx - x0)
        if math.hypot(hx - x0, hy - y0) > 0.1:
            s[S_TURN] = 1.0 if cross > 0 else -1.0
        else:
            s[S_TURN] = -1.0 if s[S_LAST_EPHI] >= 0 else 1.0
        return status
    if t - s[S_LAST_SEEN] <= p[P_HOLD]:
        s[S_MODE] = MODE_HOLD
        hx, hy = to_robot_frame(s[S_HELD_X], s[S_HELD_Y], ox, oy, oc, os_)
        return _steer(p, s, hx, hy, dx, dy, ds, ax, ay, as_)
    s[S_MODE] = MODE_SEARCH
    s[S_E_D] = s[S_E_PHI] = math.nan
    s[S_V_REF] = 0.0
    s[S_W_REF] = s[S_TURN] * p[P_SEARCH]
    return OK


@njit(cache=True)
def _steer(p, s, x, y, dx, dy, ds, ax, ay, as_):
    e_d, e_phi = tracking_errors(x, y, p[P_D_D], p[P_PHI_D])
    s[S_E_D], s[S_E_PHI] = e_d, e_phi
    s[S_LAST_EPHI] = e_phi
    if math.isnan(e_d) or math.isnan(e_phi):
        return BAD_INPUT
    s[S_V_REF] = table(dx, dy, ds, e_d)
    s[S_W_REF] = table(ax, ay, as_, e_phi)
    return OK


# ---------------------------------------------------------------- running metrics
@njit(cache=True)
def metrics_step(a, k, tol, e_d_true, e_phi_true, tau_r, tau_l, slip):
    """Fold control step k into the running metrics (:mod:`stereotrack.sim.metrics` from the
    whole trajectory): the capture index is one past the last step outside the band, so the
    sums after capture restart at every step outside it (the std by Welford's recurrence)."""
    a[A_STEPS] = k + 1
    if abs(e_d_true) <= tol:
        if a[A_FIRST_IN] < 0.0:
            a[A_FIRST_IN] = k
        n = a[A_N_AFTER] + 1.0
        a[A_N_AFTER] = n
        a[A_SUM_ED] += e_d_true
        delta = e_d_true - a[A_MEAN_ED]
        a[A_MEAN_ED] += delta / n
        a[A_M2_ED] += delta * (e_d_true - a[A_MEAN_ED])
        a[A_SUM_ED2] += e_d_true * e_d_true
        a[A_SUM_EPHI2] += e_phi_true * e_phi_true
    else:  # outside (or NaN): capture can only come later
        a[A_LAST_OUT] = k
        a[A_N_AFTER] = a[A_SUM_ED] = a[A_MEAN_ED] = a[A_M2_ED] = 0.0
        a[A_SUM_ED2] = a[A_SUM_EPHI2] = 0.0
    if a[A_FIRST_IN] >= 0.0:
        m = abs(e_d_true)
        if not (m <= a[A_MAX_IN]):  # NaN propagates, as np.max does
            a[A_MAX_IN] = m
    a[A_SUM_TAU2] += tau_r * tau_r + tau_l * tau_l
    m = abs(slip)
    if not (m <= a[A_SLIP_MAX]):
        a[A_SLIP_MAX] = m


@njit(cache=True)
def metrics_frame(a, valid, est_x, est_y, true_x, true_y):
    """Fold a perception update into the running metrics: valid fraction, lost events, and
    the range and bearing errors of a valid estimate against the truth."""
    a[A_FRAMES] += 1.0
    if valid:
        a[A_VALID] += 1.0
        a[A_N_SEEN] += 1.0
        e = math.hypot(est_x, est_y) - math.hypot(true_x, true_y)
        a[A_SUM_RANGE] += e
        a[A_SUM_RANGE2] += e * e
        b = (math.atan2(est_y, est_x) - math.atan2(true_y, true_x) + math.pi) % TWO_PI - math.pi
        a[A_SUM_BEARING2] += b * b
    elif a[A_PREV_VALID] > 0.0:
        a[A_LOST] += 1.0
    a[A_PREV_VALID] = 1.0 if valid else 0.0
