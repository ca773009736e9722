"""The control laws and the model world's equations as compiled per-lane functions, written once,
and the model world's whole loop over lanes (:func:`run_block`).

Each law works on one lane's rows of two float64 arrays: ``p`` (the lane's parameters, laid out
by the ``P_*`` indices below, packed by :mod:`.pack`) and ``s`` (its state, ``S_*``); the
running metrics have theirs (``A_*``). :func:`run_block` calls them for every lane of a batch;
the general Python loop (:mod:`stereotrack.sim.runner`, e.g. in the PyBullet world) calls the
same functions with one lane through :mod:`.single`. The reference implementations they follow,
operation by operation, are the pure-Python ones in :mod:`stereotrack.control` (eq. 1–2
odometry, eq. 15–18 follower, eq. 19–20 PD law), :mod:`stereotrack.perception` (the analytic
stereo error model, drops, latency, the field of view and the crossing occluder) and the model
world's RK4 of eq. 4 and eq. 13 (its reference is kept in the tests).

Compiled with numba (``cache=True``, no ``fastmath``; the laws without reference counting):
IEEE operations in the written order. The bits differ from the references' in two places: sin,
cos, atan2 and hypot are fdlibm's algorithms compiled in (within an ulp of the C library's,
which CPython's ``math`` calls, at a tenth of the cost), and the RK4 stages' cos and sin come from
rotating the step's by the small angles between them. A kernel's trajectory agrees with the
references' to 1e-9 in every column; the Python loop calls these same laws, so it agrees with
the kernel bit for bit.

Everything compiled lives in this one file on purpose: numba's cache checks only the stamp of
the file that holds a function, so a kernel cached in another file would keep stale copies of
laws (or of the layout's indices) changed here.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from stereotrack.sim.results import COL, COLUMNS

# The laws allocate nothing, so they run without numba's reference counting: the counting of
# their array arguments, done at every call, would cost more than most laws themselves. They are
# inlined into their callers at numba's level: called as separate functions, each call passes
# every array argument as its struct of seven or nine words, which cost more than the laws.
law = njit(cache=True, _nrt=False, inline="always")
scalar = njit(cache=True, _nrt=False)
"""The laws of scalars only (the elementary functions): calls that pass a few registers, left
to LLVM (inlining them at numba's level too would multiply the compile time)."""

# ---------------------------------------------------------------- lane parameters (p)
P_R, P_RC, P_K_OMEGA, P_INV_M, P_INV_I, P_CV, P_CW, P_H, P_DT = range(9)
"""Robot and timing: wheel radius r, half axle r_c, r/(2r_c), 1/m, 1/I, m·d/m, m·d/I, the
physics period h and the control period."""
P_KAPPA_V, P_KAPPA_W, P_PD_CV, P_PD_CW, P_DECAY_V, P_DECAY_W, P_INV_DT = range(9, 16)
P_PD_M, P_PD_I, P_PD_MD, P_HALF_R, P_INV_RC, P_LIMIT = range(16, 22)
"""The PD law's discretisation (:func:`stereotrack.control.pd.discretise`); the torque limit
(inf: none)."""
P_D_D, P_PHI_D, P_HOLD, P_SEARCH = range(22, 26)
"""The follower: d_d, φ_d, hold time, search rate."""
P_NOISY, P_SCALE_FB, P_FB, P_OFFSET, P_FOCAL, P_SIGMA_D, P_SIGMA_U = range(26, 33)
"""Perception: 1 noisy (the stereo error model) or 0 ideal; its constants."""
P_FOV, P_HALF_FOV, P_CROSS, P_CROSS_FIRST, P_CROSS_PERIOD, P_CROSS_HALF = range(33, 39)
"""Scene faults: field of view on/off and hfov/2; crossing occluder on/off, first centre time,
period and half the occluded interval (width/(2·speed))."""
P_DROP_P, P_DROP_STAY, P_DROP_ENTER, P_LATENCY = range(39, 43)
"""Timing faults: drop probability, burst persistence, P(good → bad), latency [frames]."""
P_START_X, P_START_Y, P_START_TH = range(43, 46)
P_FF, P_FF_GAIN, P_FF_Q, P_FF_R2, P_FF_MIN_RANGE = range(46, 51)
"""Feed-forward: on/off, its gain, the velocity filter's σ_a² and σ_z², the smallest range."""
P_REF_ALPHA = 51
"""The PD law's smoothing of its references (0: none)."""
P_FF_TURN_GAIN, P_FF_FADE = 52, 53
"""Feed-forward: the gain of its ω term; the |e_d| over which it fades out (0: never)."""
N_P = 54

# ---------------------------------------------------------------- lane state (s)
S_X, S_Y, S_TH, S_V, S_W, S_FORCE, S_MOMENT = range(7)
"""Model world: pose, body velocity, the held force (τ_R + τ_L)/r and moment r_c(τ_R − τ_L)/r."""
S_PREV_VREF, S_PREV_WREF = range(7, 9)
"""PD law: the previous references."""
S_OX, S_OY, S_OTH, S_OCOS, S_OSIN = range(9, 14)
"""Odometry: pose and the cos/sin of its heading."""
S_MODE, S_E_D, S_E_PHI, S_V_REF, S_W_REF, S_LAST_SEEN, S_LAST_EPHI = range(14, 21)
S_HELD_X, S_HELD_Y, S_TURN, S_HEAD, S_TAIL = range(21, 26)
"""Follower: mode (0 track, 1 hold, 2 search), the errors it saw, its outputs, when and where
(odometry frame) the target was last seen, the search direction and the sighting ring."""
S_EST_X, S_EST_Y, S_VALID, S_FRAME, S_BAD, S_USED, S_UNIFORM, S_FAILED = range(26, 34)
S_EST_R, S_EST_A = 34, 35
"""Perception loop: the current estimate, frames perceived, the drop chain's state (−1 before
the first frame), normals and uniforms consumed in the current block, and whether the lane went
non-finite (the kernel stops it there); the range and bearing (hypot, atan2) of the last
estimate the follower tracked, which the running metrics reuse."""
S_KF_ON, S_KF_T, S_KF_X, S_KF_Y, S_KF_VX, S_KF_VY, S_KF_P00, S_KF_P01, S_KF_P11 = range(36, 45)
S_HELD_VX, S_HELD_VY = 45, 46
"""Feed-forward: the velocity filter (:class:`stereotrack.control.follower.VelocityFilter`) and
the target's velocity when last seen (odometry frame)."""
S_REF_V1, S_REF_V2, S_REF_W1, S_REF_W2 = range(47, 51)
"""The PD law's smoothed references, two stages each."""
N_S = 51

# running metrics (a): see :func:`metrics_step`
(A_STEPS, A_LAST_OUT, A_FIRST_IN, A_MAX_IN, A_N_AFTER, A_SUM_ED, A_MEAN_ED, A_M2_ED, A_SUM_ED2,
 A_SUM_EPHI2, A_SUM_TAU2, A_SLIP_MAX, A_FRAMES, A_VALID, A_LOST, A_GAP_LOST, A_N_SEEN,
 A_SUM_RANGE, A_SUM_RANGE2, A_SUM_BEARING2) = range(20)  # fmt: skip
A_PREV_TAU_R, A_PREV_TAU_L, A_FLIPS_R, A_FLIPS_L, A_SUM_DTAU2 = range(20, 25)
"""Torque smoothness after capture: the previous step's torques, each wheel's sign changes and
the sum of squared step-to-step torque changes."""
A_LAST_VALID_T, A_DROPPED = 25, 26
"""Losses: when the target was last seen, and the frames without it since it was first seen
(A_GAP_LOST: the current gap has been counted as a loss)."""
N_A = 27

MODE_TRACK, MODE_HOLD, MODE_SEARCH = 0.0, 1.0, 2.0

OK, BAD_INPUT = 0, 1
"""Status of a law: fine, or a non-finite input where the reference raises."""

TWO_PI = 2.0 * math.pi


def new_state(n: int) -> np.ndarray:
    """Zeroed state rows for ``n`` lanes, with the fields that do not start at 0 set."""
    s = np.zeros((n, N_S))
    s[:, S_OCOS] = 1.0
    s[:, S_MODE] = MODE_SEARCH
    s[:, S_E_D] = s[:, S_E_PHI] = math.nan
    s[:, S_LAST_SEEN] = -math.inf
    s[:, S_TURN] = -1.0
    s[:, S_EST_X] = s[:, S_EST_Y] = math.nan
    s[:, S_BAD] = -1.0
    return s


def new_metrics(n: int) -> np.ndarray:
    """Running-metric accumulators for ``n`` lanes (:func:`metrics_step`)."""
    a = np.zeros((n, N_A))
    a[:, A_LAST_OUT] = a[:, A_FIRST_IN] = -1.0
    return a


# ---------------------------------------------------------------- the elementary functions
# The C library's sin, cos, atan2 and hypot are correctly rounded (or nearly) and cost 30–40 ns a
# call, most of a control step's time. These follow fdlibm (Sun's freely distributable libm, the
# algorithms of Java's StrictMath): within an ulp of the correctly rounded values, inlined by
# the compiler, a few nanoseconds each. The reference implementations (CPython's ``math``) can
# differ from them in the last bit, hence the kernel agrees with them to 1e-9, not bit for bit.
_INV_PIO2 = 6.36619772367581382433e-01
_PIO2_1, _PIO2_1T = 1.57079632673412561417e00, 6.07710050650619224932e-11
_PIO2_2, _PIO2_2T = 6.07710050630396597660e-11, 2.02226624879595063154e-21
_S1, _S2, _S3 = -1.66666666666666324348e-01, 8.33333333332248946124e-03, -1.98412698298579493134e-04
_S4, _S5, _S6 = 2.75573137070700676789e-06, -2.50507602534068634195e-08, 1.58969099521155010221e-10
_C1, _C2, _C3 = 4.16666666666666019037e-02, -1.38888888888741095749e-03, 2.48015872894767294178e-05
_C4, _C5, _C6 = -2.75573143513906633035e-07, 2.08757232129817482790e-09, -1.13596475577881948265e-11
_REDUCE_MAX = 2.0**19 * 1.5707963267948966
"""Beyond this |x| the two-part reduction by π/2 loses bits: the library's sin and cos."""


@scalar
def _kernel_sin(x, y):
    """sin(x + y) for |x| ≤ π/4, y the tail of x (fdlibm's __kernel_sin)."""
    z = x * x
    v = z * x
    r = _S2 + z * (_S3 + z * (_S4 + z * (_S5 + z * _S6)))
    return x - ((z * (0.5 * y - v * r) - y) - v * _S1)


@scalar
def _kernel_cos(x, y):
    """cos(x + y) for |x| ≤ π/4, y the tail of x (fdlibm's __kernel_cos; its split of 1 − x²/2
    for |x| ≥ 0.3 uses x/4 cut to 24 bits, where fdlibm cuts it to 21)."""
    z = x * x
    r = z * (_C1 + z * (_C2 + z * (_C3 + z * (_C4 + z * (_C5 + z * _C6)))))
    ax = abs(x)
    if ax < 0.3:
        return 1.0 - (0.5 * z - (z * r - x * y))
    if ax > 0.78125:
        qx = 0.28125
    else:
        qx = math.floor(ax * 0.25 * 16777216.0) / 16777216.0
    hz = 0.5 * z - qx
    return (1.0 - qx) - (hz - (z * r - x * y))


@scalar
def sin_cos(x):
    """(sin x, cos x): x reduced by π/2 in two parts (fdlibm's medium range), then the kernels
    of its quadrant; the library's beyond |x| = 2¹⁹·π/2 and for inf or NaN."""
    if not abs(x) <= _REDUCE_MAX:
        return math.sin(x), math.cos(x)
    if abs(x) <= 0.7853981633974483:
        return _kernel_sin(x, 0.0), _kernel_cos(x, 0.0)
    fn = math.floor(x * _INV_PIO2 + 0.5)
    r = x - fn * _PIO2_1
    w = fn * _PIO2_1T
    y0 = r - w
    if abs(w) > 1e-9 * abs(y0):  # cancellation: the second part of π/2 as well
        t = r
        w = fn * _PIO2_2
        r = t - w
        w = fn * _PIO2_2T - ((t - r) - w)
        y0 = r - w
    y1 = (r - y0) - w
    sn, cs = _kernel_sin(y0, y1), _kernel_cos(y0, y1)
    q = int(fn) & 3
    if q == 0:
        return sn, cs
    if q == 1:
        return cs, -sn
    if q == 2:
        return -sn, -cs
    return -cs, sn


SMALL_ANGLE = 0.5
"""[rad] Up to this |d| the series of :func:`series_sin_cos` are within an ulp; a lane whose
angular speed would step further per physics step (ω > SMALL_ANGLE / h: 120 rad/s at 240 Hz)
leaves the kernel for the Python loop, whose :func:`small_sin_cos` calls :func:`sin_cos`."""


@law
def series_sin_cos(d):
    """(sin d, cos d) by their Taylor series to d¹⁵ and d¹⁶: for |d| ≤ :data:`SMALL_ANGLE` the
    truncation is below 1e-19. Inlined, without a branch: the kernel's RK4 over a tile of lanes
    is vectorised with it."""
    d2 = d * d
    ps = -1.0 / 1307674368000.0  # Horner in d²: −1/15!, 1/13!, …, −1/3!
    ps = 1.0 / 6227020800.0 + d2 * ps
    ps = -1.0 / 39916800.0 + d2 * ps
    ps = 1.0 / 362880.0 + d2 * ps
    ps = -1.0 / 5040.0 + d2 * ps
    ps = 1.0 / 120.0 + d2 * ps
    ps = -1.0 / 6.0 + d2 * ps
    pc = 1.0 / 20922789888000.0  # 1/16!, −1/14!, …, −1/2
    pc = -1.0 / 87178291200.0 + d2 * pc
    pc = 1.0 / 479001600.0 + d2 * pc
    pc = -1.0 / 3628800.0 + d2 * pc
    pc = 1.0 / 40320.0 + d2 * pc
    pc = -1.0 / 720.0 + d2 * pc
    pc = 1.0 / 24.0 + d2 * pc
    pc = -0.5 + d2 * pc
    return d + d * d2 * ps, 1.0 + d2 * pc


@scalar
def small_sin_cos(d):
    """(sin d, cos d) of the small angle between RK4 stages: :func:`series_sin_cos` up to
    :data:`SMALL_ANGLE`, :func:`sin_cos` beyond."""
    if not abs(d) <= SMALL_ANGLE:
        return sin_cos(d)
    return series_sin_cos(d)


_ATAN_HI = (4.63647609000806093515e-01, 7.85398163397448278999e-01,
            9.82793723247329054082e-01, 1.57079632679489655800e00)  # fmt: skip
_ATAN_LO = (2.26987774529616870924e-17, 3.06161699786838301793e-17,
            1.39033110312309984516e-17, 6.12323399573676603587e-17)  # fmt: skip
_AT0, _AT1, _AT2 = (
    3.33333333333329318027e-01,
    -1.99999999998764832476e-01,
    1.42857142725034663711e-01,
)
_AT3, _AT4, _AT5 = (
    -1.11111104054623557880e-01,
    9.09088713343650656196e-02,
    -7.69187620504482999495e-02,
)
_AT6, _AT7, _AT8 = (
    6.66107313738753120669e-02,
    -5.83357013379057348645e-02,
    4.97687799461593236017e-02,
)
_AT9, _AT10 = -3.65315727442169155270e-02, 1.62858201153657823623e-02
_PI_LO = 1.2246467991473531772e-16


@scalar
def _atan_pos(x):
    """atan(x) for finite x ≥ 0 (fdlibm's atan: four reference points, one polynomial)."""
    if x >= 7.378697629483821e19:  # 2**66
        return _ATAN_HI[3] + _ATAN_LO[3]
    if x < 0.4375:
        if x < 1.862645149230957e-09:  # 2**-29
            return x
        i = -1
    elif x < 1.1875:
        if x < 0.6875:
            i, x = 0, (2.0 * x - 1.0) / (2.0 + x)
        else:
            i, x = 1, (x - 1.0) / (x + 1.0)
    elif x < 2.4375:
        i, x = 2, (x - 1.5) / (1.0 + 1.5 * x)
    else:
        i, x = 3, -1.0 / x
    z = x * x
    w = z * z
    s1 = z * (_AT0 + w * (_AT2 + w * (_AT4 + w * (_AT6 + w * (_AT8 + w * _AT10)))))
    s2 = w * (_AT1 + w * (_AT3 + w * (_AT5 + w * (_AT7 + w * _AT9))))
    if i < 0:
        return x - x * (s1 + s2)
    return _ATAN_HI[i] - ((x * (s1 + s2) - _ATAN_LO[i]) - x)


@scalar
def atan2(y, x):
    """atan2(y, x) as fdlibm computes it for finite x ≠ 0 (the library's for zeros, inf, NaN:
    their signs and quadrants are its rules)."""
    if not (math.isfinite(x) and math.isfinite(y)) or x == 0.0 or y == 0.0:
        return math.atan2(y, x)
    ay, ax = abs(y), abs(x)
    if ay > 1.152921504606847e18 * ax:  # |y/x| > 2**60
        z = 0.5 * math.pi + 0.5 * _PI_LO
        return z if y > 0.0 else -z
    if x < 0.0 and ay < 8.673617379884035e-19 * ax:  # |y/x| < 2**-60
        z = 0.0
    else:
        z = _atan_pos(ay / ax)
    if x > 0.0:
        return z if y > 0.0 else -z
    z = math.pi - (z - _PI_LO)
    return z if y > 0.0 else -z


@scalar
def hypot(x, y):
    """√(x² + y²) with one rounding more than the library's ``hypot`` (within an ulp), which
    it falls back to where the squares would overflow or underflow."""
    q = x * x + y * y
    if 1e-290 < q < 1e290:
        return math.sqrt(q)
    return math.hypot(x, y)


# ---------------------------------------------------------------- eq. 15–16
@scalar
def wrap_pi(a):
    """``(a + π) % 2π − π`` with Python's float ``%``, without the library call when a + π is
    within one period of [0, 2π) (the same numbers: fmod is exact there)."""
    b = a + math.pi
    if b == 0.0:
        m = 0.0  # Python's % gives +0.0 for a zero remainder
    elif 0.0 <= b < TWO_PI:
        m = b
    elif -TWO_PI <= b < 0.0:
        m = b + TWO_PI
    else:
        m = b % TWO_PI
    return m - math.pi


@scalar
def tracking_errors(x, y, d_d, phi_d):
    """Eq. 15–16 (:func:`stereotrack.control.errors.tracking_errors`): (e_d [m], e_φ [rad,
    positive = target to the right]) of a robot-frame point (x, y)."""
    return hypot(x, y) - d_d, wrap_pi(-atan2(y, x) - phi_d)


@scalar
def to_robot_frame(px, py, x, y, c, s):
    """A world point in the frame of a robot at (x, y) with heading cos c, sin s."""
    dx, dy = px - x, py - y
    return c * dx + s * dy, -s * dx + c * dy


@scalar
def robot_frame(px, py, x, y, th):
    """A world point in the frame of a robot at (x, y) with heading th, with the kernel's cos
    and sin (:func:`sin_cos`): what the Python loop uses, so that it sees what the kernel does."""
    sn, c = sin_cos(th)
    return to_robot_frame(px, py, x, y, c, sn)


# ---------------------------------------------------------------- the fuzzy table (eq. 17–18)
@law
def table(kx, ky, ks, kg, x):
    """The fast path of a fuzzy controller (:meth:`.LookupTable.scalar_function`): the end
    values outside the knots, else ``slope_j·(x − x_j) + y_j`` at the last knot x_j ≤ x.

    The knot is found as ``bisect_right`` finds it, from a start given by a uniform grid over
    the knots (``kg``: its origin, inverse cell width, and per cell the last knot at or before
    the cell's start; :func:`.pack.tables`) and a short walk. ``x`` must not be NaN (the callers
    check)."""
    n = kx.shape[0]
    if x <= kx[0]:
        return ky[0]
    if x >= kx[n - 1]:
        return ky[n - 1]
    cells = kg.shape[0] - 2
    c = int((x - kg[0]) * kg[1])
    c = min(max(c, 0), cells - 1)
    j = int(kg[2 + c])
    while j > 0 and kx[j] > x:
        j -= 1
    while kx[j + 1] <= x:
        j += 1
    xj = kx[j]
    if x == xj:
        return ky[j]
    return ks[j] * (x - xj) + ky[j]


# ---------------------------------------------------------------- eq. 19–20
@law
def pd_torques(p, s, v_ref, omega_ref, v, omega):
    """The PD speed loop (:class:`stereotrack.control.pd.SpeedController`): (status, τ_R, τ_L);
    status :data:`BAD_INPUT` (and no torque) for a non-finite input."""
    if not (
        math.isfinite(v_ref) and math.isfinite(omega_ref) and math.isfinite(v)
        and math.isfinite(omega)
    ):  # fmt: skip
        return BAD_INPUT, 0.0, 0.0
    a = p[P_REF_ALPHA]
    if a != 0.0:
        s[S_REF_V1] += a * (v_ref - s[S_REF_V1])
        s[S_REF_V2] += a * (s[S_REF_V1] - s[S_REF_V2])
        s[S_REF_W1] += a * (omega_ref - s[S_REF_W1])
        s[S_REF_W2] += a * (s[S_REF_W1] - s[S_REF_W2])
        v_ref, omega_ref = s[S_REF_V2], s[S_REF_W2]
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
@law
def apply_torques(p, s, tau_r, tau_l):
    """Hold wheel torques (``ModelWorld.apply_torques``); False for a non-finite torque."""
    if not (math.isfinite(tau_r) and math.isfinite(tau_l)):
        return False
    r = p[P_R]
    s[S_FORCE] = (tau_r + tau_l) / r
    s[S_MOMENT] = p[P_RC] * (tau_r - tau_l) / r
    return True


@law
def rk4_substep(x, y, th, v, w, f_m, moment_i, cv, cw, c1, s1, h, series):
    """One classical RK4 step of eq. 4 and eq. 13 over h with the torques held (force/m
    ``f_m``, moment/I ``moment_i``; ``cv``, ``cw``: m·d/m, m·d/I), from the heading's cos ``c1``
    and sin ``s1``. The stages' cos and sin rotate (c1, s1) by the small angles between them:
    by :func:`series_sin_cos` with ``series`` (no branch: the kernel's vectorised tiles), else
    :func:`small_sin_cos`. Returns the new state, the new heading's cos and sin, and the largest
    |angle| rotated by (for the tiles' check against :data:`SMALL_ANGLE`)."""
    h2 = 0.5 * h
    h6 = h / 6.0
    a1, b1 = f_m + cv * w * w, moment_i - cw * w * v
    v2, w2 = v + h2 * a1, w + h2 * b1
    sd, cd = series_sin_cos(h2 * w) if series else small_sin_cos(h2 * w)
    c2, s2 = c1 * cd - s1 * sd, s1 * cd + c1 * sd
    a2, b2 = f_m + cv * w2 * w2, moment_i - cw * w2 * v2
    v3, w3 = v + h2 * a2, w + h2 * b2
    sd, cd = series_sin_cos(h2 * w2) if series else small_sin_cos(h2 * w2)
    c3, s3 = c1 * cd - s1 * sd, s1 * cd + c1 * sd
    a3, b3 = f_m + cv * w3 * w3, moment_i - cw * w3 * v3
    v4, w4 = v + h * a3, w + h * b3
    sd, cd = series_sin_cos(h * w3) if series else small_sin_cos(h * w3)
    c4, s4 = c1 * cd - s1 * sd, s1 * cd + c1 * sd
    a4, b4 = f_m + cv * w4 * w4, moment_i - cw * w4 * v4
    x += h6 * (v * c1 + 2.0 * (v2 * c2 + v3 * c3) + v4 * c4)
    y += h6 * (v * s1 + 2.0 * (v2 * s2 + v3 * s3) + v4 * s4)
    dth = h6 * (w + 2.0 * (w2 + w3) + w4)
    th += dth
    v += h6 * (a1 + 2.0 * (a2 + a3) + a4)
    w += h6 * (b1 + 2.0 * (b2 + b3) + b4)
    sd, cd = series_sin_cos(dth) if series else small_sin_cos(dth)
    c1, s1 = c1 * cd - s1 * sd, s1 * cd + c1 * sd
    big = max(abs(h2 * w), abs(h2 * w2), abs(h * w3), abs(dth))
    return x, y, th, v, w, c1, s1, big


@law
def rk4(p, s, n, c, sn):
    """Advance n physics steps: classical RK4 on eq. 4 and eq. 13 with the torques held.

    ``c``, ``sn``: cos θ and sin θ of the current heading (the caller has them: the robot frame
    needs them too). The later stages' and substeps' headings differ from it by small angles;
    their cos and sin come from rotating (c, sn) by those angles (:func:`small_sin_cos`), within
    an ulp or two of the reference's library calls."""
    f_m, moment_i = s[S_FORCE] * p[P_INV_M], s[S_MOMENT] * p[P_INV_I]
    x, y, th, v, w, c1, s1 = s[S_X], s[S_Y], s[S_TH], s[S_V], s[S_W], c, sn
    for _ in range(n):
        x, y, th, v, w, c1, s1, _ = rk4_substep(
            x, y, th, v, w, f_m, moment_i, p[P_CV], p[P_CW], c1, s1, p[P_H], False
        )
    s[S_X], s[S_Y], s[S_TH], s[S_V], s[S_W] = x, y, th, v, w


@law
def rk4_steps(p, s, n):
    """:func:`rk4` from the state's own heading (the model world's ``step``)."""
    th = s[S_TH]
    sn, c = sin_cos(th)
    rk4(p, s, n, c, sn)


TILE = 16
"""Lanes per tile: the kernel runs a tile's control step lane by lane, then the physics of all
its lanes in one loop (:func:`rk4_tile`), which the compiler vectorises."""
T_X, T_Y, T_TH, T_V, T_W, T_FM, T_MI, T_CV, T_CW, T_C, T_S, T_DMAX = range(12)
"""A tile's rows: pose and body velocity, force/m and moment/I, m·d/m and m·d/I, cos and sin
of the heading, and the largest small angle a lane's stages turned by."""
N_T = 12


@njit(cache=True, _nrt=False)
def rk4_tile(tile, count, substeps, h):
    """:func:`rk4` for the first ``count`` lanes of a tile (rows ``T_*``): the same
    :func:`rk4_substep`, its stages' cos and sin by :func:`series_sin_cos` (no branch, so the
    loop over lanes is vectorised; up to :data:`SMALL_ANGLE` the same bits as :func:`rk4`'s);
    ``T_DMAX`` gets the largest |angle| each lane's series took, for the caller to check."""
    xs, ys, ths, vs, ws = tile[T_X], tile[T_Y], tile[T_TH], tile[T_V], tile[T_W]
    fms, mis, cvs, cws = tile[T_FM], tile[T_MI], tile[T_CV], tile[T_CW]
    cs, ss, dmax = tile[T_C], tile[T_S], tile[T_DMAX]
    for j in range(count):
        dmax[j] = 0.0
    for _ in range(substeps):
        for j in range(count):
            xs[j], ys[j], ths[j], vs[j], ws[j], cs[j], ss[j], big = rk4_substep(
                xs[j], ys[j], ths[j], vs[j], ws[j], fms[j], mis[j], cvs[j], cws[j], cs[j],
                ss[j], h, True,
            )  # fmt: skip
            dmax[j] = max(dmax[j], big)


# ---------------------------------------------------------------- eq. 1–2, odometry
@law
def measured_velocity(p, s):
    """What the wheel encoders report, through eq. 1–2: (φ̇_R, φ̇_L, v, ω) of the state."""
    r, rc = p[P_R], p[P_RC]
    v, w = s[S_V], s[S_W]
    phi_r, phi_l = (v + rc * w) / r, (v - rc * w) / r
    return phi_r, phi_l, r * (phi_r + phi_l) * 0.5, p[P_K_OMEGA] * (phi_r - phi_l)


@law
def odometry(p, s, phi_r, phi_l, dt):
    """Dead reckoning over dt [s] (:class:`stereotrack.control.robot.Odometry`): the arc of
    (v, ω) from the wheel rates."""
    v = p[P_R] * (phi_r + phi_l) / 2.0
    omega = p[P_K_OMEGA] * (phi_r - phi_l)
    dth = omega * dt
    th = s[S_OTH]
    if abs(dth) < 1e-9:
        s_mid, c_mid = sin_cos(th + 0.5 * dth)
        s[S_OX] += v * dt * c_mid
        s[S_OY] += v * dt * s_mid
        th_new = th + dth
        s[S_OSIN], s[S_OCOS] = sin_cos(th_new)
    else:
        radius = v / omega
        th_new = th + dth
        s_new, c_new = sin_cos(th_new)
        s[S_OX] += radius * (s_new - s[S_OSIN])
        s[S_OY] -= radius * (c_new - s[S_OCOS])
        s[S_OCOS], s[S_OSIN] = c_new, s_new
    s[S_OTH] = th_new


# ---------------------------------------------------------------- perception and its faults
@law
def perceive(p, s, xr, yr, bearing, t_world, normals, uniforms, ring):
    """One camera frame of analytic perception: the stereo error model (or the truth), the
    field of view and the crossing occluder (which hide the target but never skip the model's
    draws), then frame drops and latency; the estimate goes to ``s[S_EST_*]``.

    ``bearing`` is atan2(yr, xr) (the caller has it). ``normals`` and ``uniforms`` are the
    lane's pre-drawn numbers for this block, consumed from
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
    if p[P_FOV] != 0.0 and not (xr > 0.0 and abs(bearing) <= p[P_HALF_FOV]):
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


@scalar
def _round_half_even(x):
    """Python's ``round(x)`` of a float (ties to even), as a float."""
    r = math.floor(x)
    d = x - r
    if d > 0.5 or (d == 0.5 and r % 2.0 != 0.0):
        r += 1.0
    return r


# ---------------------------------------------------------------- eq. 15–18 and the lost target
@law
def follower(p, s, hist, t, x, y, valid, ox, oy, oc, os_, dx, dy, ds, dg, ax, ay, as_, ag):
    """One perception result (:class:`stereotrack.control.follower.TargetFollower`): track with
    a valid estimate, hold the last one (kept in the odometry frame) for ``hold_time``, then
    search toward where the target went. Updates ``s[S_MODE …]``; returns the status
    (:data:`BAD_INPUT` where the reference raises on a NaN fuzzy input).

    (ox, oy) is the odometry position and (oc, os_) the cos/sin of its heading; ``hist``
    (3 × cap, cap a power of two) the ring of sightings (t, x, y) of the last second;
    (dx, dy, ds, dg) and (ax, ay, as_, ag) the distance and angle controllers' tables
    (:func:`table`)."""
    ff = p[P_FF] != 0.0
    track = valid and math.isfinite(x) and math.isfinite(y)
    if track:
        s[S_MODE] = MODE_TRACK
        hx = ox + oc * x - os_ * y
        hy = oy + os_ * x + oc * y
        s[S_HELD_X], s[S_HELD_Y] = hx, hy
        if ff:
            if t - s[S_LAST_SEEN] > p[P_HOLD]:  # a new sighting after a search
                s[S_KF_ON] = 0.0
            velocity_filter(p, s, t, hx, hy)
            s[S_HELD_VX], s[S_HELD_VY] = s[S_KF_VX], s[S_KF_VY]
        s[S_LAST_SEEN] = t
        gx, gy = x, y
    elif t - s[S_LAST_SEEN] <= p[P_HOLD]:
        s[S_MODE] = MODE_HOLD
        hx, hy = s[S_HELD_X], s[S_HELD_Y]
        if ff:  # the held point walks on at the target's last velocity
            age = t - s[S_LAST_SEEN]
            hx, hy = hx + s[S_HELD_VX] * age, hy + s[S_HELD_VY] * age
        gx, gy = to_robot_frame(hx, hy, ox, oy, oc, os_)
    else:
        s[S_MODE] = MODE_SEARCH
        s[S_E_D] = s[S_E_PHI] = math.nan
        s[S_V_REF] = 0.0
        s[S_W_REF] = s[S_TURN] * p[P_SEARCH]
        return OK
    # one call site each (the laws are inlined: a second site would compile them twice)
    status = _steer(p, s, gx, gy, dx, dy, ds, dg, ax, ay, as_, ag)
    if ff:
        feed_forward(p, s, oc, os_, dy, ay)
    if track:  # the sightings of the last second decide which way a search would turn
        mask = hist.shape[1] - 1  # the capacity is a power of two
        tail = int(s[S_TAIL])
        slot = tail & mask
        hist[0, slot], hist[1, slot], hist[2, slot] = t, hx, hy
        tail += 1
        head = int(s[S_HEAD])
        old = t - 1.0
        while hist[0, head & mask] < old:
            head += 1
        s[S_HEAD], s[S_TAIL] = head, tail
        x0, y0 = hist[1, head & mask], hist[2, head & mask]
        rx, ry = hx - ox, hy - oy
        cross = rx * (hy - y0) - ry * (hx - x0)
        if hypot(hx - x0, hy - y0) > 0.1:
            s[S_TURN] = 1.0 if cross > 0 else -1.0
        else:
            s[S_TURN] = -1.0 if s[S_LAST_EPHI] >= 0 else 1.0
    return status


@law
def velocity_filter(p, s, t, zx, zy):
    """The follower's constant-velocity filter of the target (odometry frame;
    :class:`stereotrack.control.follower.VelocityFilter`): predict to t, correct with (zx, zy)."""
    if s[S_KF_ON] == 0.0:
        s[S_KF_ON] = 1.0
        s[S_KF_X], s[S_KF_Y], s[S_KF_VX], s[S_KF_VY] = zx, zy, 0.0, 0.0
        s[S_KF_P00], s[S_KF_P01], s[S_KF_P11] = p[P_FF_R2], 0.0, 4.0
        s[S_KF_T] = t
        return
    dt = t - s[S_KF_T]
    if dt > 0.0:
        q = p[P_FF_Q]
        s[S_KF_X] += s[S_KF_VX] * dt
        s[S_KF_Y] += s[S_KF_VY] * dt
        dt2 = dt * dt
        s[S_KF_P00] += 2.0 * dt * s[S_KF_P01] + dt2 * s[S_KF_P11] + 0.25 * q * dt2 * dt2
        s[S_KF_P01] += dt * s[S_KF_P11] + 0.5 * q * dt2 * dt
        s[S_KF_P11] += q * dt2
        s[S_KF_T] = t
    inv = 1.0 / (s[S_KF_P00] + p[P_FF_R2])
    k0, k1 = s[S_KF_P00] * inv, s[S_KF_P01] * inv
    ix, iy = zx - s[S_KF_X], zy - s[S_KF_Y]
    s[S_KF_X] += k0 * ix
    s[S_KF_Y] += k0 * iy
    s[S_KF_VX] += k1 * ix
    s[S_KF_VY] += k1 * iy
    s[S_KF_P11] -= k1 * s[S_KF_P01]
    s[S_KF_P01] *= 1.0 - k0
    s[S_KF_P00] *= 1.0 - k0


@law
def feed_forward(p, s, oc, os_, dy, ay):
    """Add the target's velocity to the fuzzy outputs (the reference's ``_feed_forward``): along
    the heading to v, across it over the range (which :func:`_steer` left in S_EST_R) to ω;
    each sum within its controller's output span (the ends of its table ``dy``, ``ay``); both
    faded out linearly over |e_d| ≤ P_FF_FADE, if set."""
    vx, vy = s[S_HELD_VX], s[S_HELD_VY]
    vxr, vyr = oc * vx + os_ * vy, -os_ * vx + oc * vy
    rng = max(s[S_EST_R], p[P_FF_MIN_RANGE])
    g, gw = p[P_FF_GAIN], p[P_FF_TURN_GAIN]
    if p[P_FF_FADE] > 0.0:
        share = max(0.0, 1.0 - abs(s[S_E_D]) / p[P_FF_FADE])
        g, gw = g * share, gw * share
    n, m = dy.shape[0] - 1, ay.shape[0] - 1
    v = min(max(s[S_V_REF] + g * vxr, min(dy[0], dy[n])), max(dy[0], dy[n]))
    w = min(max(s[S_W_REF] + gw * vyr / rng, min(ay[0], ay[m])), max(ay[0], ay[m]))
    s[S_V_REF], s[S_W_REF] = v, w


@law
def _steer(p, s, x, y, dx, dy, ds, dg, ax, ay, as_, ag):
    r, a = hypot(x, y), atan2(y, x)
    s[S_EST_R], s[S_EST_A] = r, a
    e_d, e_phi = r - p[P_D_D], wrap_pi(-a - p[P_PHI_D])
    s[S_E_D], s[S_E_PHI] = e_d, e_phi
    s[S_LAST_EPHI] = e_phi
    if math.isnan(e_d) or math.isnan(e_phi):
        return BAD_INPUT
    s[S_V_REF] = table(dx, dy, ds, dg, e_d)
    s[S_W_REF] = table(ax, ay, as_, ag, e_phi)
    return OK


# ---------------------------------------------------------------- running metrics
@law
def metrics_step(a, k, tol, e_d_true, e_phi_true, tau_r, tau_l, slip):
    """Fold control step k into the running metrics (:mod:`stereotrack.sim.metrics` from the
    whole trajectory): the capture index is one past the last step outside the band, so the
    sums after capture restart at every step outside it (the std by Welford's recurrence; the
    torque's sign changes and step-to-step changes over the pairs of steps after capture)."""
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
        if n > 1.0:  # the pair (k − 1, k) lies after capture
            if tau_r * a[A_PREV_TAU_R] < 0.0:
                a[A_FLIPS_R] += 1.0
            if tau_l * a[A_PREV_TAU_L] < 0.0:
                a[A_FLIPS_L] += 1.0
            dr, dl = tau_r - a[A_PREV_TAU_R], tau_l - a[A_PREV_TAU_L]
            a[A_SUM_DTAU2] += dr * dr + dl * dl
    else:  # outside (or NaN): capture can only come later
        a[A_LAST_OUT] = k
        a[A_N_AFTER] = a[A_SUM_ED] = a[A_MEAN_ED] = a[A_M2_ED] = 0.0
        a[A_SUM_ED2] = a[A_SUM_EPHI2] = 0.0
        a[A_FLIPS_R] = a[A_FLIPS_L] = a[A_SUM_DTAU2] = 0.0
    a[A_PREV_TAU_R], a[A_PREV_TAU_L] = tau_r, tau_l
    if a[A_FIRST_IN] >= 0.0:
        m = abs(e_d_true)
        if not (m <= a[A_MAX_IN]):  # NaN propagates, as np.max does
            a[A_MAX_IN] = m
    a[A_SUM_TAU2] += tau_r * tau_r + tau_l * tau_l
    m = abs(slip)
    if not (m <= a[A_SLIP_MAX]):
        a[A_SLIP_MAX] = m


@law
def metrics_frame(a, t, hold, valid, est_r, est_a, true_r, true_a):
    """Fold a perception update at time t [s] into the running metrics: valid fraction, the
    range and bearing errors of a valid estimate (range ``est_r``, bearing ``est_a``, as hypot
    and atan2 give them) against the truth's, lost events (the target, once seen, unseen for
    longer than ``hold`` [s], the follower's hold time; once per gap) and dropped frames (the
    frames without it once it was first seen)."""
    a[A_FRAMES] += 1.0
    if valid:
        a[A_VALID] += 1.0
        a[A_N_SEEN] += 1.0
        e = est_r - true_r
        a[A_SUM_RANGE] += e
        a[A_SUM_RANGE2] += e * e
        b = wrap_pi(est_a - true_a)
        a[A_SUM_BEARING2] += b * b
        a[A_LAST_VALID_T] = t
        a[A_GAP_LOST] = 0.0
    elif a[A_N_SEEN] > 0.0:
        a[A_DROPPED] += 1.0
        if a[A_GAP_LOST] == 0.0 and t - a[A_LAST_VALID_T] > hold:
            a[A_LOST] += 1.0
            a[A_GAP_LOST] = 1.0


@law
def metrics_frame_xy(a, t, hold, valid, est_x, est_y, true_x, true_y):
    """:func:`metrics_frame` from robot-frame points."""
    metrics_frame(
        a, t, hold, valid, hypot(est_x, est_y), atan2(est_y, est_x),
        hypot(true_x, true_y), atan2(true_y, true_x),
    )  # fmt: skip


# ---------------------------------------------------------------- the model world's loop
# the row layout the kernel writes (trajectory.csv's columns)
(C_T, C_X, C_Y, C_TH, C_V, C_W, C_VREF, C_WREF, C_TAUR, C_TAUL, C_TX, C_TY, C_EX, C_EY, C_VALID,
 C_ED, C_EPHI, C_XR, C_YR, C_ED_TRUE, C_EPHI_TRUE, C_SLIP, C_MODE, C_TRACK) = range(24)  # fmt: skip
assert COLUMNS[C_MODE] == "mode" and COL["e_phi_true"] == C_EPHI_TRUE and len(COLUMNS) == 24
assert COLUMNS[C_TRACK] == "track_id"  # no tracker in the kernel: always −1
N_COLUMNS = len(COLUMNS)


@njit(cache=True, _nrt=False)
def run_block(
    p, s, a, hist, ring, normals, uniforms, targets, lane_target, k0, n, every, substeps,
    control_rate, tol, dx, dy, ds, dg, ax, ay, as_, ag, rows, tile,
):  # fmt: skip
    """Advance every lane from control step ``k0`` by ``n`` steps: the model world's whole
    control loop, a tile of :data:`TILE` lanes after another: each step, every lane's control
    (:func:`_control_step`), then the tile's physics in one vectorised loop (:func:`rk4_tile`).
    A lane never reads another's numbers and the vectorised loop does per lane the operations of
    its scalar remainder, so a lane's result does not depend on its neighbours or on their
    count. Per step, exactly the sequence of :func:`stereotrack.sim.runner.run`: sense (pose,
    encoder rates, odometry) → at the perception rate perceive, the timing faults, the follower
    → the PD law → the running metrics (and the trajectory row, when rows are wanted) → RK4 over
    the physics substeps. What changes between blocks (the random numbers, the target
    positions) the caller refills (:mod:`.lanes`).

    Args:
        p, s, a: the lanes' parameters, state and running metrics (rows of :mod:`.laws`).
        hist, ring: per lane, the follower's sightings (3 × cap) and the latency ring.
        normals, uniforms: per lane, this block's pre-drawn normals and uniforms.
        targets: (paths, n, 2) target positions of the block's steps; ``lane_target`` the
            path of each lane.
        every, substeps: control steps per perception frame, physics steps per control step.
        control_rate: [Hz]; tol: the capture band [m].
        dx, dy, ds, dg, ax, ay, as_, ag: the distance and angle controllers' tables.
        rows: (lanes, n, columns) to receive the trajectory rows, or (0, 0, 0) for none.
        tile: (N_T, TILE) work space of the physics.

    A lane whose numbers go non-finite where the reference raises is marked ``S_FAILED`` and
    stops there (its caller re-runs it through the Python loop for the reference's error), as
    does one that turns faster than :data:`SMALL_ANGLE` per physics step.
    """
    write = rows.shape[0] > 0
    lanes, width = p.shape[0], tile.shape[1]
    for t0 in range(0, lanes, width):
        count = min(width, lanes - t0)
        h = p[t0, P_H]  # the lanes of a batch share their rates
        for j in range(count):
            pi, si = p[t0 + j], s[t0 + j]
            tile[T_CV, j], tile[T_CW, j] = pi[P_CV], pi[P_CW]
            tile[T_X, j], tile[T_Y, j], tile[T_TH, j] = si[S_X], si[S_Y], si[S_TH]
            tile[T_V, j], tile[T_W, j] = si[S_V], si[S_W]
            tile[T_FM, j] = tile[T_MI, j] = 0.0
        for jj in range(n):
            k = k0 + jj
            t = k / control_rate
            perceiving = k % every == 0
            for j in range(count):
                i = t0 + j
                pi, si = p[i], s[i]
                if si[S_FAILED] == 0.0 and not _control_step(
                    pi, si, a[i], hist[i], ring[i], normals[i], uniforms[i], targets,
                    lane_target[i], k, jj, t, perceiving, substeps, tol,
                    dx, dy, ds, dg, ax, ay, as_, ag, rows, i, write, tile, j,
                ):  # fmt: skip
                    si[S_FAILED] = 1.0
            rk4_tile(tile, count, substeps, h)
            for j in range(count):
                si = s[t0 + j]
                if si[S_FAILED] != 0.0:
                    continue
                if not tile[T_DMAX, j] <= SMALL_ANGLE:  # rk4 would take its other branch
                    si[S_FAILED] = 1.0
                    continue
                si[S_X], si[S_Y], si[S_TH] = tile[T_X, j], tile[T_Y, j], tile[T_TH, j]
                si[S_V], si[S_W] = tile[T_V, j], tile[T_W, j]


@law
def _control_step(
    pi, si, ai, hist, ring, normals, uniforms, targets, path, k, jj, t, perceiving, substeps,
    tol, dx, dy, ds, dg, ax, ay, as_, ag, rows, i, write, tile, j,
):  # fmt: skip
    """One lane's control step k (the block's jj-th) of :func:`run_block`, up to the torques,
    which it leaves in the tile's column j with the heading's cos and sin for the physics;
    False where the lane fails (a non-finite number where the reference raises)."""
    d_d, phi_d = pi[P_D_D], pi[P_PHI_D]
    x, y, th = si[S_X], si[S_Y], si[S_TH]
    phi_r, phi_l, vm, wm = measured_velocity(pi, si)
    if k:
        odometry(pi, si, phi_r, phi_l, pi[P_DT])
    tx, ty = targets[path, jj, 0], targets[path, jj, 1]
    sn, c = sin_cos(th)
    xr, yr = to_robot_frame(tx, ty, x, y, c, sn)
    r_true, a_true = hypot(xr, yr), atan2(yr, xr)
    if perceiving:
        t_world = (k * substeps) * pi[P_H]
        perceive(pi, si, xr, yr, a_true, t_world, normals, uniforms, ring)
        valid = si[S_VALID] > 0.0
        status = follower(
            pi, si, hist, t, si[S_EST_X], si[S_EST_Y], valid, si[S_OX], si[S_OY],
            si[S_OCOS], si[S_OSIN], dx, dy, ds, dg, ax, ay, as_, ag,
        )  # fmt: skip
        if status != 0:
            return False
        if valid and si[S_MODE] == MODE_TRACK:  # the follower has the estimate's polar
            est_r, est_a = si[S_EST_R], si[S_EST_A]
        elif valid:
            est_r, est_a = hypot(si[S_EST_X], si[S_EST_Y]), atan2(si[S_EST_Y], si[S_EST_X])
        else:
            est_r = est_a = 0.0
        metrics_frame(ai, t, pi[P_HOLD], valid, est_r, est_a, r_true, a_true)
    status, tau_r, tau_l = pd_torques(pi, si, si[S_V_REF], si[S_W_REF], vm, wm)
    if status != 0:
        return False
    e_d_true, e_phi_true = r_true - d_d, wrap_pi(-a_true - phi_d)
    metrics_step(ai, k, tol, e_d_true, e_phi_true, tau_r, tau_l, 0.0)
    if write:
        row = rows[i, jj]
        row[C_T], row[C_X], row[C_Y], row[C_TH] = t, x, y, th
        row[C_V], row[C_W], row[C_VREF], row[C_WREF] = vm, wm, si[S_V_REF], si[S_W_REF]
        row[C_TAUR], row[C_TAUL], row[C_TX], row[C_TY] = tau_r, tau_l, tx, ty
        row[C_EX], row[C_EY], row[C_VALID] = si[S_EST_X], si[S_EST_Y], si[S_VALID]
        row[C_ED], row[C_EPHI], row[C_XR], row[C_YR] = si[S_E_D], si[S_E_PHI], xr, yr
        row[C_ED_TRUE], row[C_EPHI_TRUE] = e_d_true, e_phi_true
        row[C_SLIP], row[C_MODE], row[C_TRACK] = 0.0, si[S_MODE], -1.0
    if not apply_torques(pi, si, tau_r, tau_l):
        return False
    tile[T_FM, j] = si[S_FORCE] * pi[P_INV_M]
    tile[T_MI, j] = si[S_MOMENT] * pi[P_INV_I]
    tile[T_C, j], tile[T_S, j] = c, sn
    return True


# ---------------------------------------------------------------- the PD step response over lanes
# (appended for `stereotrack tune pd`: each lane a robot and its gains, packed by
# pack_robot + pack_speed_loop; the same laws, in the order of stereotrack.sim.step.step_response)
STEP_V, STEP_W, STEP_TAU_R, STEP_TAU_L = range(4)
"""The columns :func:`step_lanes` writes per control step."""


@njit(cache=True, _nrt=False)
def step_lanes(p, s, v_ref, w_ref, n_steps, substeps, out):
    """The PD speed loop's step response (the paper's Fig. 6) of every lane: from the state
    ``s`` (rest: :func:`new_state`), ``n_steps`` control periods of measure (eq. 1–2) → PD law
    (eq. 19–20) with the references (v_ref, ω_ref) held → torques held over ``substeps`` RK4
    physics steps. ``out`` (lanes, n_steps, 4) receives, per period, the measured (v, ω) at
    its start and the torques applied over it (:data:`STEP_V` …), as the rows of
    :func:`stereotrack.sim.step.step_response`. A lane whose law meets a non-finite number
    gets NaN rows from there on and no torque (the reference raises)."""
    for i in range(p.shape[0]):
        pi, si = p[i], s[i]
        for k in range(n_steps):
            _, _, vm, wm = measured_velocity(pi, si)
            status, tau_r, tau_l = pd_torques(pi, si, v_ref, w_ref, vm, wm)
            if status != OK or not apply_torques(pi, si, tau_r, tau_l):
                for j in range(k, n_steps):
                    for c in range(4):
                        out[i, j, c] = math.nan
                break
            row = out[i, k]
            row[STEP_V], row[STEP_W], row[STEP_TAU_R], row[STEP_TAU_L] = vm, wm, tau_r, tau_l
            rk4_steps(pi, si, substeps)
