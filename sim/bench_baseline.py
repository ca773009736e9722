"""The numpy lane engine that the compiled kernel replaced, kept only as ``stereotrack bench``'s
baseline for ``batch_model_world`` (the ratio of the two is measured in the same run). Nothing
else uses it.

It integrates N lanes together, one numpy pass per control step, in the single run's order of
operations; its elementwise ``hypot`` and ``atan2`` reproduce CPython's ``math`` bits (see
:func:`exact_hypot`, :func:`exact_atan2`)."""

from __future__ import annotations

import math
import time
from collections.abc import Sequence
from dataclasses import dataclass
from functools import cache

import numpy as np

from stereotrack.control.fuzzy import FuzzyController
from stereotrack.control.pd import SpeedController
from stereotrack.perception.model import NoisyPerception
from stereotrack.perception.noise import FrameDrops, Latency
from stereotrack.sim import build
from stereotrack.sim.config import ScenarioConfig
from stereotrack.sim.results import COL, COLUMNS
from stereotrack.sim.stop import sigint_flag

__all__ = ["baseline_throughput", "exact_atan2", "exact_hypot", "numerics_match"]

_C = COL
# the engine writes these pairs as one (2, lanes) block of a row
assert all(_C[b] == _C[a] + 1 for a, b in (("v", "omega"), ("omega", "v_ref"),
           ("v_ref", "omega_ref"), ("tau_r", "tau_l"), ("target_x", "target_y"),
           ("true_x", "true_y")))  # fmt: skip
_NCOL = len(COLUMNS)
_BLOCK = 1024  # control steps per block of pre-drawn random numbers and target positions
_MEMORY = 1.5e9  # bytes of trajectory a batch holds at once; more lanes run in several passes
# (1000 lanes of 60 s at 120 Hz fit one pass: one pass of n lanes costs about as many numpy calls
# as a pass of n/2, so splitting a batch nearly doubles the loop's fixed costs)
_MAX_LANES = 1024
_STAGE = 32  # control steps staged step-major before they go to the lane-major trajectory


# ---------------------------------------------------------------- exact elementwise math
_SPLIT = 134217729.0  # Veltkamp's constant 2**27 + 1


def _square_error(a: np.ndarray, p: np.ndarray) -> np.ndarray:
    """a² − p exactly, for p = fl(a²): Dekker's TwoProduct with Veltkamp's split (the unique
    exact error, so the same number CPython's ``fma(a, a, −p)`` gives)."""
    t = a * _SPLIT
    ah = t - a
    np.subtract(t, ah, out=ah)  # ah = t − (t − a)
    al = a - ah
    m = ah * al
    np.multiply(ah, ah, out=t)
    np.subtract(p, t, out=t)  # p − ah·ah
    t -= m
    t -= m
    np.multiply(al, al, out=al)
    np.subtract(al, t, out=al)  # al·al − (((p − ah·ah) − m) − m)
    return al


_MIN_NORMAL = 2.2250738585072014e-308
_MAP_BELOW = 320  # up to this many elements, a Python map over math.hypot is faster
_MAX_FLOAT = 1.7976931348623157e308


def exact_hypot(x: np.ndarray, y: np.ndarray) -> np.ndarray:
    """Elementwise ``math.hypot(x, y)``, bit for bit: CPython's ``vector_norm`` for two
    coordinates (Modules/mathmodule.c: power-of-two scaling, exact squares, compensated sum,
    differentially corrected square root) in numpy operations. Zero, subnormal and non-finite
    inputs (where CPython takes other branches) go through ``math.hypot`` itself.

    The two coordinates' scaling, squares and square errors are computed stacked (one numpy
    call for both); CPython's additions of negated products are written as subtractions
    (IEEE ``a + (−b)`` is ``a − b``); the rest in place. The same operations, in CPython's
    order."""
    if not (type(x) is type(y) is np.ndarray and x.dtype == y.dtype == float
            and x.shape == y.shape):  # fmt: skip
        x, y = np.broadcast_arrays(np.asarray(x, dtype=float), np.asarray(y, dtype=float))
    if x.ndim == 0:
        return exact_hypot(x.reshape(1), y.reshape(1))[0]
    if x.size <= _MAP_BELOW:  # math.hypot itself: fewer calls than the ~50 numpy ones below
        it = map(math.hypot, x.ravel().tolist(), y.ravel().tolist())
        return np.fromiter(it, float, x.size).reshape(x.shape)
    a = np.stack((x, y))
    np.abs(a, out=a)
    mx = np.maximum(a[0], a[1])
    all_good = bool(mx.min() >= _MIN_NORMAL) and bool(mx.max() <= _MAX_FLOAT)  # NaN: False
    if not all_good:
        good = (mx >= _MIN_NORMAL) & (mx <= _MAX_FLOAT)
        mx, a = np.where(good, mx, 1.0), np.where(good, a, 0.5)
    scale = np.ldexp(1.0, -np.frexp(mx)[1])
    sc = a * scale  # sx, sy
    sq = sc * sc  # hx, hy
    err = _square_error(sc, sq)  # the exact errors of hx, hy
    hx, hy = sq
    c1 = hx + 1.0
    f2 = 1.0 - c1
    f2 += hx  # (1 − c1) + hx
    f1 = err[0] + 0.0
    c2 = c1 + hy
    np.subtract(c1, c2, out=c1)
    c1 += hy
    f2 += c1  # f2 + ((c1 − c2) + hy)
    f1 += err[1]
    h = c2 - 1.0
    h += f1 + f2
    np.sqrt(h, out=h)
    hh = h * h
    c3 = c2 - hh  # c2 + (−h·h)
    np.subtract(c2, c3, out=c2)
    c2 -= hh
    f2 += c2  # f2 + ((c2 − c3) + (−h·h))
    f1 -= _square_error(h, hh)  # f1 + (−(h·h − fl(h·h)))
    c3 -= 1.0
    f1 += f2
    c3 += f1  # c3 − 1 + (f1 + f2)
    hh = 2.0 * h
    c3 /= hh
    c3 += h  # h + (…)/(2h)
    c3 /= scale
    out = c3
    if not all_good:
        bad = np.flatnonzero(~good.ravel())
        flat = out.reshape(-1)
        xs, ys = x.reshape(-1), y.reshape(-1)
        flat[bad] = [math.hypot(xs[i], ys[i]) for i in bad]
    return out


def _atan2_reversed(y: np.ndarray, x: np.ndarray) -> np.ndarray:
    # numpy's SIMD (SVML) arctan2 takes only forward strides; on reversed views it runs its
    # scalar loop, i.e. libm's atan2, which is what math.atan2 calls. Checked by
    # numerics_match() before it is trusted.
    return np.arctan2(y[::-1], x[::-1])[::-1]


def _atan2_mapped(y: np.ndarray, x: np.ndarray) -> np.ndarray:
    out = np.fromiter(map(math.atan2, y.tolist(), x.tolist()), float, y.size)
    return out


def exact_atan2(y: np.ndarray, x: np.ndarray) -> np.ndarray:
    """Elementwise ``math.atan2(y, x)``, bit for bit (see the module docstring)."""
    fn = _atan2_reversed if _atan2_reversed_ok() else _atan2_mapped
    if type(x) is type(y) is np.ndarray and x.dtype == y.dtype == float and x.ndim == y.ndim == 1:
        if x.shape == y.shape:
            return fn(y, x)
    y, x = np.broadcast_arrays(np.asarray(y, dtype=float), np.asarray(x, dtype=float))
    shape = y.shape
    y, x = y.reshape(-1), x.reshape(-1)
    return fn(y, x).reshape(shape)


@cache
def _atan2_reversed_ok() -> bool:
    rng = np.random.default_rng(16)
    y = np.concatenate([rng.uniform(-9, 9, 4000), [0.0, -0.0, 0.0, -0.0, 1.0, -1.0]])
    x = np.concatenate([rng.uniform(-9, 9, 4000), [0.0, 0.0, -1.0, -1.0, 0.0, 0.0]])
    want = np.array([math.atan2(a, b) for a, b in zip(y.tolist(), x.tolist(), strict=True)])
    return np.array_equal(_atan2_reversed(y, x).view(np.int64), want.view(np.int64))


def tracking_errors(x, y, d_d, phi_d) -> tuple[np.ndarray, np.ndarray]:
    """Eq. 15–16 elementwise, bit for bit :func:`stereotrack.control.errors.tracking_errors`:
    (e_d [m], e_φ [rad, positive = target to the right]) of robot-frame points (x, y)."""
    e_d = exact_hypot(x, y)
    e_d -= d_d
    e_phi = -exact_atan2(y, x)  # a new contiguous array; then − φ_d + π, wrapped, − π in place
    e_phi -= phi_d
    e_phi += math.pi
    np.remainder(e_phi, 2.0 * math.pi, out=e_phi)
    e_phi -= math.pi
    return e_d, e_phi


@cache
def numerics_match() -> bool:
    """Whether this numpy's elementwise functions give Python's bits (checked once on a few
    thousand values over the ranges a simulation sees): np.cos, np.sin, np.remainder and
    :func:`exact_hypot`. If not, :func:`run_batch` runs everything singly."""
    rng = np.random.default_rng(20170101)
    a = np.concatenate([rng.uniform(-8, 8, 2000), rng.uniform(-1e3, 1e3, 2000), [0.0, -0.0]])
    b = np.concatenate([rng.uniform(-8, 8, 2000), rng.uniform(-1e-3, 1e-3, 2000), [0.0, 3.0]])
    la, lb = a.tolist(), b.tolist()
    # also into a row of a 2-D buffer at an odd offset (the engine's cos/sin write into rows of
    # stacked arrays): the result must not depend on alignment or on the output array
    rows = np.empty((2, a.size + 1))
    np.cos(a[::-1].copy(), out=rows[0, 1:])
    np.sin(a[::-1].copy(), out=rows[1, 1:])
    checks = (
        (np.cos(a), [math.cos(v) for v in la]),
        (np.sin(a), [math.sin(v) for v in la]),
        (rows[0, 1:], [math.cos(v) for v in la[::-1]]),
        (rows[1, 1:], [math.sin(v) for v in la[::-1]]),
        (np.remainder(a, 2.0 * math.pi), [v % (2.0 * math.pi) for v in la]),
        (exact_hypot(a, b), [math.hypot(u, v) for u, v in zip(la, lb, strict=True)]),
        (exact_atan2(a, b), [math.atan2(u, v) for u, v in zip(la, lb, strict=True)]),
    )
    return all(
        np.array_equal(got.view(np.int64), np.array(want).view(np.int64)) for got, want in checks
    )


def _beyond(x: np.ndarray, y: np.ndarray, limit: float) -> np.ndarray:
    """``math.hypot(x, y) > limit`` elementwise: numpy's hypot (within an ulp or two of
    CPython's) decides, :func:`exact_hypot` only where it is too close to call."""
    approx = np.hypot(x, y)
    close = np.abs(approx - limit) <= 1e-12 * limit
    if close.any():
        approx = np.where(close, exact_hypot(x, y), approx)
    return approx > limit


# ---------------------------------------------------------------- the engine


@dataclass
class _Outcome:
    data: np.ndarray  # (lanes, steps run, columns): each lane's rows contiguous
    failed: np.ndarray  # bool per lane: went non-finite (re-run singly)
    interrupted: bool
    wall_time: float


def _lane_array(cfgs: Sequence[ScenarioConfig], get) -> np.ndarray:
    return np.array([float(get(c)) for c in cfgs], dtype=float)


def _simulate(
    cfgs: Sequence[ScenarioConfig],
    distance: FuzzyController,
    angle: FuzzyController,
    out: np.ndarray | None = None,
) -> _Outcome:
    """Run the lanes (configs sharing :func:`batch_key`) to the end; the trajectory of every
    lane in COLUMNS order, exactly as runner.run records it, in ``out`` (lanes, steps, columns)
    if given (a buffer reused from pass to pass costs no new page faults)."""
    n = len(cfgs)
    c0 = cfgs[0]
    rates = c0.rates
    every, substeps = rates.perception_every, rates.substeps
    control_rate = rates.control
    dt = 1.0 / control_rate
    h = 1.0 / rates.physics  # ModelWorld.physics_dt
    h2, h6 = 0.5 * h, h / 6.0
    n_steps = max(1, round(c0.duration * control_rate))
    lanes = np.arange(n)
    L = lambda get: _lane_array(cfgs, get)  # noqa: E731

    # robot (ModelWorld and the runner's encoder model)
    r, rc = L(lambda c: c.robot.wheel_radius), L(lambda c: c.robot.half_axle)
    k_omega = r / (2.0 * rc)
    mass, inertia = L(lambda c: c.robot.mass), L(lambda c: c.robot.inertia)
    inv_m, inv_i = 1.0 / mass, 1.0 / inertia
    md = mass * L(lambda c: c.robot.com_offset)
    cv, cw = md * inv_m, md * inv_i
    # The RK4 state in stacked rows, so that the same formula for x and y (or for v, ω and θ)
    # is one numpy call: the same operations, element by element, in the same order.
    # b = moment_i − cw·ω·v is computed as moment_i + (−cw)·ω·v: negation is exact, and
    # IEEE a − b is a + (−b).
    pos = np.array([L(lambda c: c.start.x), L(lambda c: c.start.y)])  # x, y
    state = np.array([np.zeros(n), np.zeros(n), L(lambda c: c.start.theta)])  # v, ω, θ
    rot = np.empty((3, n))  # cos θ, sin θ, −sin θ
    force = np.zeros((2, n))  # f_m, moment_i: the applied torques, held over the substeps
    coef = np.array([cv, -cw])
    trig = [np.empty((2, n)) for _ in range(4)]  # cos, sin of θ at the four RK4 stages
    slope = [np.empty((3, n)) for _ in range(4)]  # (v̇, ω̇, θ̇) at the four stages
    mid = [np.empty((3, n)) for _ in range(3)]  # the states of stages 2–4
    acc2, acc3 = np.empty((2, n)), np.empty((3, n))

    def derivative(st: np.ndarray, out: np.ndarray) -> None:
        """(f_m + cv·ω·ω, moment_i − cw·ω·v, ω) of a (v, ω, θ) state, into out."""
        np.multiply(coef, st[1], out=out[:2])
        np.multiply(out[:2], st[1::-1], out=out[:2])
        np.add(force, out[:2], out=out[:2])
        np.copyto(out[2], st[1])

    # PD speed loop: the constants of each lane's own SpeedController
    pds = [SpeedController(c.robot, c.controller, 1.0 / c.rates.control) for c in cfgs]
    P = lambda name: np.array([getattr(p, name) for p in pds], dtype=float)  # noqa: E731
    kappa_v, kappa_w, pcv, pcw = P("_kappa_v"), P("_kappa_w"), P("_cv"), P("_cw")
    decay_v, decay_w, inv_h = P("_decay_v"), P("_decay_w"), P("_inv_h")
    pm, pinertia, pmd, half_r, inv_rc = P("_m"), P("_inertia"), P("_md"), P("_half_r"), P("_inv_rc")
    limit = np.array([math.inf if p.torque_limit is None else p.torque_limit for p in pds])
    limited = bool(np.isfinite(limit).any())
    # stacked like the RK4 state (see above): rows (v, ω) of the PD law's pairs of formulas;
    # ω's "− pcw·ω·v" and g1's "− pmd·ω·ω" as additions of the negated coefficient
    pd_kappa, pd_c, pd_decay = (
        np.array([kappa_v, kappa_w]),
        np.array([pcv, -pcw]),
        np.array([decay_v, decay_w]),
    )
    pd_mass, pd_md = np.array([pm, pinertia]), np.array([-pmd, pmd])
    prev_ref = np.zeros((2, n))  # the previous (v_ref, ω_ref)
    force_k = np.array([np.ones(n), rc])  # 1·(τr + τl) is exact
    force_inv = np.array([inv_m, inv_i])

    # follower
    ctl = [c.controller for c in cfgs]
    d_d, phi_d = L(lambda c: c.controller.d_d), L(lambda c: c.controller.phi_d)
    hold_time = np.array([c.hold_time for c in ctl], dtype=float)
    search_rate = np.array([c.search_rate for c in ctl], dtype=float)
    last_seen = np.full(n, -math.inf)
    last_e_phi = np.zeros(n)
    hx = np.zeros(n)
    hy = np.zeros(n)
    turn = np.full(n, -1.0)
    cap = int(control_rate / every) + 8  # sightings within the last second, plus margin
    hist_t = np.zeros((n, cap))
    hist_x = np.zeros((n, cap))
    hist_y = np.zeros((n, cap))
    head = np.zeros(n, dtype=np.int64)
    tail = np.zeros(n, dtype=np.int64)
    synced, head_s, tail_s = True, 0, 0  # see TargetFollower._remember below
    zeros = np.zeros(n)  # mode 0 (track) in every lane; never written to

    # odometry (control.robot.Odometry), and the cos/sin of its heading, carried along
    ox, oy, oth = np.zeros(n), np.zeros(n), np.zeros(n)
    co, so = np.cos(oth), np.sin(oth)

    # targets
    paths = [build.make_target(c) for c in cfgs]

    # perception and timing faults, each lane with its single run's generators
    block = every * -(-_BLOCK // every)  # a whole number of perception frames
    frames_per_block = block // every
    noisy = np.zeros(n, dtype=bool)
    p_rngs: list[np.random.Generator | None] = [None] * n
    scale_fb, fb, offset, negf, focal, sig_d, sig_u = (np.ones(n) for _ in range(7))
    drop_rngs: list[np.random.Generator | None] = [None] * n
    drop_p, drop_stay, drop_enter = np.zeros(n), np.zeros(n), np.zeros(n)
    latency = np.zeros(n, dtype=np.int64)
    for i, c in enumerate(cfgs):
        perception_rng, noise_rng, _ = build.generators(c.seed)
        _, stages = c.noise.build(noise_rng)
        perceive = build.make_perception(c, perception_rng, None)
        if isinstance(perceive, NoisyPerception):
            noisy[i] = True
            p_rngs[i] = perceive.rng
            fb[i], offset[i] = perceive.fb, perceive.disparity_offset
            scale_fb[i] = perceive.disparity_scale * perceive.fb
            focal[i], negf[i] = perceive.model.focal_px, -perceive.model.focal_px
            sig_d[i], sig_u[i] = perceive.model.sigma_d, perceive.model.sigma_u
        for stage in stages:
            if isinstance(stage, FrameDrops):
                drop_rngs[i] = stage.rng
                drop_p[i], drop_stay[i], drop_enter[i] = stage.p, stage.p_stay, stage.p_enter
            elif isinstance(stage, Latency):
                latency[i] = stage.n
    any_noisy, all_noisy, drops = bool(noisy.any()), bool(noisy.all()), drop_p > 0
    any_drops = bool(drops.any())
    noisy_idx, drop_idx = np.flatnonzero(noisy), np.flatnonzero(drops)
    normals = np.zeros((n, 2 * frames_per_block + 2))
    for i in noisy_idx:
        normals[i] = p_rngs[i].standard_normal(normals.shape[1])
    used = np.zeros(n, dtype=np.int64)  # normals consumed in the current block
    uniforms = np.zeros((n, frames_per_block))
    bad = np.zeros(n, dtype=bool)
    ring = int(latency.max()) + 1
    lat_x, lat_y = np.full((n, ring), math.nan), np.full((n, ring), math.nan)
    lat_valid = np.zeros((n, ring), dtype=bool)
    any_latency = bool(latency.any())

    # the loop state the runner carries between perception updates
    est_x = np.full(n, math.nan)
    est_y = np.full(n, math.nan)
    valid = np.zeros(n, dtype=bool)
    e_d = np.full(n, math.nan)
    e_phi = np.full(n, math.nan)
    v_ref = np.zeros(n)
    omega_ref = np.zeros(n)
    mode = np.full(n, 2.0)
    failed = np.zeros(n, dtype=bool)

    data = np.empty((n, n_steps, _NCOL)) if out is None else out
    # Each step's row goes to a small step-major stage (one contiguous write per column, in
    # cache); every _STAGE steps the stage gets its true errors and is transposed into data.
    stage = np.empty((_STAGE, _NCOL, n))
    stage[:, _C["slip"], :] = 0.0  # ModelWorld.lateral_slip()
    ed_true, ephi_true = _C["e_d_true"], _C["e_phi_true"]
    done = 0  # steps moved from stage to data

    def flush(end: int) -> None:
        part = stage[: end - done]
        # the true errors (eq. 15–16 from ground truth)
        part[:, ed_true], part[:, ephi_true] = tracking_errors(
            part[:, _C["true_x"]], part[:, _C["true_y"]], d_d, phi_d
        )
        data[:, done:end, :] = part.transpose(2, 0, 1)

    frame = 0
    t_blk = np.empty((0, 2, n))
    wall0 = time.perf_counter()
    with sigint_flag() as stop, np.errstate(all="ignore"):
        k = 0
        for k in range(n_steps):
            if stop:
                break
            j = k % block
            if j == 0:  # next block: target positions, refilled random-number buffers
                steps = np.arange(k, min(k + block, n_steps), dtype=np.int64) * substeps
                tw = steps * h  # ModelWorld.time = step count × physics_dt
                t_blk = np.empty((len(tw), 2, n))  # per step: (target x, target y)
                for i, path in enumerate(paths):
                    t_blk[:, 0, i], t_blk[:, 1, i] = path.positions(tw)
                for i in noisy_idx:
                    u = int(used[i])
                    if u:
                        normals[i, :-u] = normals[i, u:]
                        normals[i, -u:] = p_rngs[i].standard_normal(u)
                used[:] = 0
                for i in drop_idx:
                    uniforms[i] = drop_rngs[i].random(frames_per_block)
            if k - done == _STAGE:
                flush(k)
                done = k
            t = k / control_rate
            row = stage[k - done]
            row[_C["t"]] = t
            x, y = pos
            v, w, th = state
            row[_C["robot_x"]], row[_C["robot_y"]], row[_C["robot_theta"]] = x, y, th
            phi_r, phi_l = (v + rc * w) / r, (v - rc * w) / r
            vwm = row[_C["v"] : _C["omega"] + 1]  # (v, ω) measured, written straight into the row
            vm, wm = vwm
            np.multiply(r, phi_r + phi_l, out=vm)
            vm *= 0.5
            np.subtract(phi_r, phi_l, out=wm)
            wm *= k_omega
            if k:  # Odometry.update(phi_r, phi_l, dt)
                ov = vm  # r·(φr + φl)/2, the same number as r·(φr + φl)·0.5
                dth = wm * dt
                oth_new = oth + dth
                c_new, s_new = np.cos(oth_new), np.sin(oth_new)
                radius = ov / wm
                nx = ox + radius * (s_new - so)
                ny = oy - radius * (c_new - co)
                straight = np.abs(dth) < 1e-9
                if straight.any():
                    half = oth + 0.5 * dth
                    nx = np.where(straight, ox + ov * dt * np.cos(half), nx)
                    ny = np.where(straight, oy + ov * dt * np.sin(half), ny)
                ox, oy, oth = nx, ny, oth_new
                co, so = c_new, s_new
            target = t_blk[j]
            row[_C["target_x"] : _C["target_y"] + 1] = target
            c, s = trig[0]
            np.cos(th, out=c)
            np.sin(th, out=s)
            dx, dy = target - pos
            rot[0], rot[1] = c, s
            np.negative(s, out=rot[2])
            rel = rot[::2] * dx  # (c, −s)·dx
            rel += rot[1::-1] * dy  # + (s, c)·dy: (c·dx + s·dy, −s·dx + c·dy)
            xr, yr = rel
            if k % every == 0:
                fj = frame % frames_per_block
                # perception
                if any_noisy:
                    ahead = noisy & ~(xr <= 0.0)  # NoisyPerception's test, NaN included
                    n_d, n_u = normals[lanes, used], normals[lanes, used + 1]
                    used += 2 * ahead
                    disparity = scale_fb / xr + offset + sig_d * n_d
                    seen = ahead & ~(disparity <= 0.0)
                    z = fb / disparity
                    u_col = negf * yr / xr + sig_u * n_u
                    ey_noisy = -u_col * z / focal
                    if all_noisy:
                        est_x = np.where(seen, z, math.nan)
                        est_y = np.where(seen, ey_noisy, math.nan)
                        valid = seen
                    else:
                        est_x = np.where(noisy, np.where(seen, z, math.nan), xr)
                        est_y = np.where(noisy, np.where(seen, ey_noisy, math.nan), yr)
                        valid = np.where(noisy, seen, True)
                else:
                    est_x, est_y, valid = xr, yr, np.ones(n, dtype=bool)
                # timing faults: drops, then latency
                if any_drops:
                    uj = uniforms[:, fj]
                    if frame == 0:
                        now_bad = uj < drop_p
                    else:
                        thr = np.where(bad, drop_stay, drop_enter)
                        now_bad = uj < np.where(drop_stay == 0.0, drop_p, thr)
                    bad = np.where(drops, now_bad, False)
                    est_x = np.where(bad, math.nan, est_x)
                    est_y = np.where(bad, math.nan, est_y)
                    valid = valid & ~bad
                if any_latency:
                    slot = frame % ring
                    lat_x[:, slot], lat_y[:, slot], lat_valid[:, slot] = est_x, est_y, valid
                    late = frame >= latency
                    src = (frame - latency) % ring
                    est_x = np.where(late, lat_x[lanes, src], math.nan)
                    est_y = np.where(late, lat_y[lanes, src], math.nan)
                    valid = late & lat_valid[lanes, src]
                frame += 1
                # the follower (TargetFollower.update)
                fin = valid & np.isfinite(est_x) & np.isfinite(est_y)
                all_fin = bool(fin.all())
                if all_fin:  # the general branch below with fin (so steer) true in every lane
                    last_seen.fill(t)
                    hx = ox + co * est_x - so * est_y
                    hy = oy + so * est_x + co * est_y
                    sd, sphi = tracking_errors(est_x, est_y, d_d, phi_d)
                    nan_in = np.isnan(sd) | np.isnan(sphi)  # a state gone non-finite
                    if nan_in.any():
                        failed |= nan_in
                        sd = np.where(nan_in, 0.0, sd)
                        sphi = np.where(nan_in, 0.0, sphi)
                    last_e_phi = sphi
                    v_ref = _table_lanes(distance, sd)  # sd, sphi: no NaN
                    omega_ref = _table_lanes(angle, sphi)
                    e_d, e_phi, mode = sd, sphi, zeros
                else:
                    hold = ~fin & (t - last_seen <= hold_time)
                    steer = fin | hold
                    last_seen = np.where(fin, t, last_seen)
                    hx = np.where(fin, ox + co * est_x - so * est_y, hx)
                    hy = np.where(fin, oy + so * est_x + co * est_y, hy)
                    hdx, hdy = hx - ox, hy - oy
                    sx = np.where(fin, est_x, co * hdx + so * hdy)
                    sy = np.where(fin, est_y, -so * hdx + co * hdy)
                    sd, sphi = tracking_errors(
                        np.where(steer, sx, 1.0), np.where(steer, sy, 0.0), d_d, phi_d
                    )
                    nan_in = steer & (np.isnan(sd) | np.isnan(sphi))  # a state gone non-finite
                    failed |= nan_in
                    sd = np.where(steer & ~nan_in, sd, 0.0)
                    sphi = np.where(steer & ~nan_in, sphi, 0.0)
                    last_e_phi = np.where(steer, sphi, last_e_phi)
                    v_ref = np.where(steer, _table_lanes(distance, sd), 0.0)
                    omega_ref = np.where(steer, _table_lanes(angle, sphi), turn * search_rate)
                    e_d = np.where(steer, sd, math.nan)
                    e_phi = np.where(steer, sphi, math.nan)
                    mode = np.where(fin, 0.0, np.where(hold, 1.0, 2.0))
                # TargetFollower._remember, for the lanes that saw the target. While every lane
                # has seen it at every frame, all lanes' sighting rings hold the same times:
                # one scalar head and tail serve them all.
                if synced and not all_fin:
                    head[:], tail[:], synced = head_s, tail_s, False
                if synced:
                    put = tail_s % cap
                    hist_t[:, put], hist_x[:, put], hist_y[:, put] = t, hx, hy
                    tail_s += 1
                    old = t - 1.0
                    while hist_t[0, head_s % cap] < old:
                        head_s += 1
                    first = head_s % cap
                    x0, y0 = hist_x[:, first], hist_y[:, first]
                    rx, ry = hx - ox, hy - oy
                    cross = rx * (hy - y0) - ry * (hx - x0)
                    moved = _beyond(hx - x0, hy - y0, 0.1)
                    side = np.where(last_e_phi >= 0, -1.0, 1.0)
                    turn = np.where(moved, np.where(cross > 0, 1.0, -1.0), side)
                elif fin.any():
                    idx = np.flatnonzero(fin)
                    put = tail[idx] % cap
                    hist_t[idx, put], hist_x[idx, put], hist_y[idx, put] = t, hx[idx], hy[idx]
                    tail[idx] += 1
                    old = t - 1.0
                    while True:
                        stale = hist_t[idx, head[idx] % cap] < old
                        if not stale.any():
                            break
                        head[idx[stale]] += 1
                    first = head[idx] % cap
                    x0, y0 = hist_x[idx, first], hist_y[idx, first]
                    hxi, hyi = hx[idx], hy[idx]
                    rx, ry = hxi - ox[idx], hyi - oy[idx]
                    cross = rx * (hyi - y0) - ry * (hxi - x0)
                    moved = _beyond(hxi - x0, hyi - y0, 0.1)
                    side = np.where(last_e_phi[idx] >= 0, -1.0, 1.0)
                    turn[idx] = np.where(moved, np.where(cross > 0, 1.0, -1.0), side)
            # PD speed loop (SpeedController.__call__)
            ref = row[_C["v_ref"] : _C["omega_ref"] + 1]
            ref[0], ref[1] = v_ref, omega_ref
            failed |= ~np.isfinite(row[_C["v"] : _C["omega_ref"] + 1]).all(axis=0)
            plus = ref - prev_ref  # (v_plus, ω_plus) = measured + κ·(ref − previous ref)
            plus *= pd_kappa
            plus += vwm
            prev_ref[:] = ref
            wv = row[_C["omega"] : _C["v"] - 1 : -1]  # (ω, v)
            inf = pd_c * wm
            inf *= wv
            inf += ref  # (v_ref + pcv·ω·ω, ω_ref − pcw·ω·v)
            dot = inf - plus
            dot *= pd_decay
            np.subtract(inf, dot, out=dot)
            dot -= vwm
            dot *= inv_h  # (v̇, ω̇)
            g = pd_md * wm
            g *= wv
            dot *= pd_mass
            g += dot  # (pm·v̇ − pmd·ω·ω, inertia·ω̇ + pmd·ω·v)
            g1, g2 = g
            g2 *= inv_rc
            taus = row[_C["tau_r"] : _C["tau_l"] + 1]
            tau_r, tau_l = taus
            np.add(g1, g2, out=tau_r)
            np.subtract(g1, g2, out=tau_l)
            taus *= half_r
            if limited:
                over = np.maximum(np.abs(tau_r), np.abs(tau_l)) > limit
                if over.any():
                    common, diff = 0.5 * (tau_r + tau_l), 0.5 * (tau_r - tau_l)
                    diff = np.maximum(-limit, np.minimum(limit, diff))
                    room = limit - np.abs(diff)
                    common = np.maximum(-room, np.minimum(room, common))
                    new_r = np.where(over, common + diff, tau_r)
                    new_l = np.where(over, common - diff, tau_l)
                    tau_r[:], tau_l[:] = new_r, new_l
            failed |= ~np.isfinite(taus).all(axis=0)
            row[_C["est_x"]], row[_C["est_y"]], row[_C["est_valid"]] = est_x, est_y, valid
            row[_C["e_d"]], row[_C["e_phi"]] = e_d, e_phi
            row[_C["true_x"] : _C["true_y"] + 1] = rel
            row[_C["mode"]] = mode
            # ModelWorld.apply_torques, then step(substeps): RK4 of eq. 4 and eq. 13
            np.add(tau_r, tau_l, out=force[0])
            np.subtract(tau_r, tau_l, out=force[1])
            force *= force_k
            force /= r
            force *= force_inv  # ((τr + τl)/r·inv_m, rc·(τr − τl)/r·inv_i)
            t1, t2, t3, t4 = trig
            d1, d2, d3, d4 = slope
            s2, s3, s4 = mid
            for sub in range(substeps):
                if sub:  # (the first substep's cos θ, sin θ are the step's, computed above)
                    np.cos(state[2], out=t1[0])
                    np.sin(state[2], out=t1[1])
                derivative(state, d1)
                np.multiply(h2, d1, out=s2)
                np.add(state, s2, out=s2)  # v + h2·a1, ω + h2·b1, θ + h2·ω
                np.cos(s2[2], out=t2[0])
                np.sin(s2[2], out=t2[1])
                derivative(s2, d2)
                np.multiply(h2, d2, out=s3)
                np.add(state, s3, out=s3)
                np.cos(s3[2], out=t3[0])
                np.sin(s3[2], out=t3[1])
                derivative(s3, d3)
                np.multiply(h, d3, out=s4)
                np.add(state, s4, out=s4)
                np.cos(s4[2], out=t4[0])
                np.sin(s4[2], out=t4[1])
                derivative(s4, d4)
                # x, y += h6·(v·c1 + 2·(v2·c2 + v3·c3) + v4·c4)  (and sin for y)
                np.multiply(t2, s2[0], out=acc2)
                acc2 += t3 * s3[0]
                acc2 *= 2.0
                np.add(t1 * state[0], acc2, out=acc2)
                acc2 += t4 * s4[0]
                acc2 *= h6
                pos += acc2
                # v, ω, θ += h6·(d1 + 2·(d2 + d3) + d4)
                np.add(d2, d3, out=acc3)
                acc3 *= 2.0
                np.add(d1, acc3, out=acc3)
                acc3 += d4
                acc3 *= h6
                state += acc3
        else:
            k = n_steps
        interrupted = bool(stop)
    wall = time.perf_counter() - wall0
    if k > done:
        flush(k)
    return _Outcome(data[:, :k], failed, interrupted, wall)


# ---------------------------------------------------------------- the bench's use


def _table_lanes(ctrl: FuzzyController, x: np.ndarray) -> np.ndarray:
    """The controller's scalar table formula elementwise (x holds no NaN)."""
    table = ctrl.table
    kx = table.x
    xc = np.maximum(x, kx[0])
    np.minimum(xc, kx[-1], out=xc)
    j = np.searchsorted(kx, xc, side="right")
    j -= 1
    xj, yj = kx[j], table.y[j]
    out = table.slope[j] * (xc - xj)
    out += yj
    return np.where(xc == xj, yj, out)


def baseline_throughput(cfgs: Sequence[ScenarioConfig]) -> tuple[float, float, np.ndarray]:
    """(robot-seconds, wall seconds, the lanes' trajectories) of one pass of the old engine over
    ``cfgs`` (one batch key, at most as many lanes as fit memory), the fuzzy tables built
    beforehand."""
    c = cfgs[0].controller
    distance = build.load_controller(c.distance_fis, "distance_fis")
    angle = build.load_controller(c.angle_fis, "angle_fis")
    wall0 = time.perf_counter()
    outcome = _simulate(cfgs, distance, angle)
    wall = time.perf_counter() - wall0
    robot_s = outcome.data.shape[1] / cfgs[0].rates.control * len(cfgs)
    return robot_s, wall, outcome.data
