"""The compiled engine against independent truths: the pure-Python reference implementations of
the laws (control/, perception/, a Python RK4 of the model world kept here), CPython's own
number formatting, and the summary computed from the whole trajectory; a lane's bytes alone and
among 1,000 others; the Python loop (what the PyBullet world runs) against the kernel."""

from __future__ import annotations

import dataclasses
import math
import random

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from stereotrack.control.errors import to_robot_frame, tracking_errors
from stereotrack.control.follower import FollowerParams, TargetFollower
from stereotrack.control.fuzzy import load_fis, shipped_fis_path
from stereotrack.control.pd import SpeedController, SpeedLoopParams
from stereotrack.control.robot import Odometry, RobotParams
from stereotrack.perception.noise import Chain
from stereotrack.sim import batch, build, metrics, runner
from stereotrack.sim.config import load_scenario
from stereotrack.sim.engine import csv as engine_csv
from stereotrack.sim.engine import lanes, laws, single
from stereotrack.sim.engine import laws as L
from stereotrack.sim.engine.lanes import lane_generators, unsupported_reason
from stereotrack.sim.engine.pack import pack_follower, pack_robot, pack_speed_loop, tables
from stereotrack.sim.results import COL, COLUMNS, MODE_CODES, RunSummary

DIST = load_fis(shipped_fis_path("distance"))
ANGLE = load_fis(shipped_fis_path("angle"))
DURATION = 8.0
SINGLE = ("tracker.enabled=false", 'scene.room.layout="none"')
"""A follow_* scenario with the single target the kernel follows (people run in Python)."""
MIXED = [
    ("paper_circle", []),
    ("paper_rectangle", []),
    ("paper_circle", ['perception="noisy"', "noise.sigma_d=1.0", "seed=3"]),
    ("paper_rectangle", ['perception="noisy"', "noise.drop_p=0.2", "seed=4"]),
    ("paper_circle", ['perception="noisy"', "noise.latency_frames=3", "seed=5"]),
    ("paper_circle", ['perception="noisy"', "noise.drop_p=0.4", "noise.drop_burst_p_stay=0.6",
                      "noise.latency_frames=1", "controller.d_d=1.0"]),
    ("paper_rectangle", ['perception="noisy"', "noise.calib_yaw=0.01",
                         "noise.calib_baseline_scale=1.05", "noise.calib_cx_offset=-3.0",
                         "controller.torque_limit=0.3"]),
    ("paper_circle", ['perception="noisy"', "noise.sigma_d=8.0", "noise.sigma_u=3.0", "seed=7",
                      "controller.d_d=0.5"]),
    # starts facing away: the target is behind the camera, so the robot searches first
    ("paper_circle", ['perception="noisy"', "start.theta=3.1", "controller.search_rate=0.7"]),
    ("paper_circle", ["controller.kpv=150.0", "controller.kdw=20.0", "start.x=2.0",
                      "target.phase_rate=-0.25"]),
    ("paper_rectangle", ['perception="noisy"', "target.clockwise=true", "target.speed=1.3",
                         "robot.mass=4.2", "seed=11", "noise.sigma_u=1.0"]),
    ("paper_circle", ['perception="noisy"', "controller.hold_time=0.1", "noise.drop_p=0.5",
                      "seed=12"]),
    # fov, crossing, sidestep (the single target: no tracker, no room)
    ("follow_faults", ['world="model"', 'perception="noisy"', "seed=2", *SINGLE]),
    ("follow_occluded", ['world="model"', 'perception="ideal"', "noise.model_fov=true", *SINGLE]),
    # the feed-forward of the target's velocity, through drops (hold) and searches
    ("paper_circle", ['perception="noisy"', "controller.feedforward=true", "controller.d_d=1.0",
                      "noise.drop_p=0.3", "noise.drop_burst_p_stay=0.8", "seed=13"]),
    ("paper_rectangle", ["controller.feedforward=true", "controller.feedforward_gain=0.5",
                         "controller.feedforward_turn_gain=0.0",
                         "controller.feedforward_fade=0.2"]),
    # the smooth maps, the references smoothed, a walker who changes pace and stops
    ("follow_pace", ['world="model"', 'perception="noisy"', "controller.reference_tau=0.15",
                     *SINGLE]),
]  # fmt: skip


def configs(duration=DURATION):
    """MIXED's configurations, ``duration`` seconds each."""
    return [load_scenario(name, [*sets, f"duration={duration}"]) for name, sets in MIXED]


def same_bits(a: np.ndarray, b: np.ndarray) -> bool:
    return a.shape == b.shape and np.array_equal(a.view(np.int64), b.view(np.int64))


def without_wall_time(summary: RunSummary) -> dict:
    return {k: v for k, v in summary.to_json().items() if k != "wall_time"}


# ---------------------------------------------------------------- the reference
class ReferenceModelWorld:
    """The model world as it was written in Python before the engine: RK4 on eq. 4 + 13."""

    def __init__(self, robot: RobotParams, target, start, physics_rate: float) -> None:
        self.robot, self.target = robot, target
        self.physics_dt = 1.0 / physics_rate
        self.steps = 0
        self.x, self.y, self.th = start
        self.v = self.w = self.force = self.moment = 0.0
        self.md = robot.mass * robot.com_offset

    @property
    def time(self) -> float:
        return self.steps * self.physics_dt

    def apply(self, tau_r: float, tau_l: float) -> None:
        assert math.isfinite(tau_r) and math.isfinite(tau_l)
        r, rc = self.robot.wheel_radius, self.robot.half_axle
        self.force, self.moment = (tau_r + tau_l) / r, rc * (tau_r - tau_l) / r

    def step(self, n: int) -> None:
        h, h2 = self.physics_dt, 0.5 * self.physics_dt
        inv_m, inv_i = 1.0 / self.robot.mass, 1.0 / self.robot.inertia
        f_m, moment_i = self.force * inv_m, self.moment * inv_i
        cv, cw = self.md * inv_m, self.md * inv_i
        x, y, th, v, w = self.x, self.y, self.th, self.v, self.w
        for _ in range(n):
            c1, s1 = math.cos(th), math.sin(th)
            a1, b1 = f_m + cv * w * w, moment_i - cw * w * v
            v2, w2, th2 = v + h2 * a1, w + h2 * b1, th + h2 * w
            c2, s2 = math.cos(th2), math.sin(th2)
            a2, b2 = f_m + cv * w2 * w2, moment_i - cw * w2 * v2
            v3, w3, th3 = v + h2 * a2, w + h2 * b2, th + h2 * w2
            c3, s3 = math.cos(th3), math.sin(th3)
            a3, b3 = f_m + cv * w3 * w3, moment_i - cw * w3 * v3
            v4, w4, th4 = v + h * a3, w + h * b3, th + h * w3
            c4, s4 = math.cos(th4), math.sin(th4)
            a4, b4 = f_m + cv * w4 * w4, moment_i - cw * w4 * v4
            x += h / 6.0 * (v * c1 + 2.0 * (v2 * c2 + v3 * c3) + v4 * c4)
            y += h / 6.0 * (v * s1 + 2.0 * (v2 * s2 + v3 * s3) + v4 * s4)
            th += h / 6.0 * (w + 2.0 * (w2 + w3) + w4)
            v += h / 6.0 * (a1 + 2.0 * (a2 + a3) + a4)
            w += h / 6.0 * (b1 + 2.0 * (b2 + b3) + b4)
        self.x, self.y, self.th, self.v, self.w = x, y, th, v, w
        self.steps += n


def reference_run(cfg) -> np.ndarray:
    """The run through the reference classes (control/, perception/) and the Python RK4: the
    trajectory rows, in COLUMNS order."""
    perception_rng, noise_rng, _ = build.generators(cfg.seed)
    _, stages = cfg.noise.build(noise_rng)
    faults = Chain(stages) if stages else None
    world = ReferenceModelWorld(
        cfg.robot, build.make_target(cfg), (cfg.start.x, cfg.start.y, cfg.start.theta),
        cfg.rates.physics,
    )  # fmt: skip
    perceive = build.make_perception(cfg, perception_rng, world)
    c = cfg.controller
    pd = SpeedController(cfg.robot, c, 1.0 / cfg.rates.control)
    distance = load_fis(shipped_fis_path(c.distance_fis))
    angle = load_fis(shipped_fis_path(c.angle_fis))
    follower = TargetFollower(distance, angle, c)
    odometry = Odometry(cfg.robot)
    rate, every, substeps = cfg.rates.control, cfg.rates.perception_every, cfg.rates.substeps
    r, rc = cfg.robot.wheel_radius, cfg.robot.half_axle
    k_omega = r / (2.0 * rc)
    rows = []
    est = (math.nan, math.nan, False)
    for k in range(max(1, round(cfg.duration * rate))):
        t = k / rate
        x, y, th = world.x, world.y, world.th
        phi_r, phi_l = (world.v + rc * world.w) / r, (world.v - rc * world.w) / r
        v, omega = r * (phi_r + phi_l) * 0.5, k_omega * (phi_r - phi_l)
        if k:
            odometry.update(phi_r, phi_l, 1.0 / rate)
        tx, ty = world.target.position(world.time)
        xr, yr = to_robot_frame(tx, ty, x, y, th)
        if k % every == 0:
            est = perceive(xr, yr)
            if faults is not None:
                est = faults(t, est)
            follower.update(t, *est, (odometry.x, odometry.y, odometry.theta))
        tau_r, tau_l = pd(follower.v_ref, follower.omega_ref, v, omega)
        e_d_true, e_phi_true = tracking_errors(xr, yr, c.d_d, c.phi_d)
        rows.append((t, x, y, th, v, omega, follower.v_ref, follower.omega_ref, tau_r, tau_l, tx,
                     ty, est[0], est[1], int(est[2]), follower.e_d, follower.e_phi, xr, yr,
                     e_d_true, e_phi_true, 0.0, MODE_CODES[follower.mode], -1))  # fmt: skip
        world.apply(tau_r, tau_l)
        world.step(substeps)
    return np.array(rows)


def close_to_reference(got: np.ndarray, want: np.ndarray, tol: float = 1e-9) -> None:
    """Every column within ``tol`` (NaN where the reference has NaN); the discrete columns
    (validity, mode) equal. The compiled ``hypot`` is the C library's, CPython's its own: the
    two differ in the last bit for a fraction of a percent of inputs."""
    assert got.shape == want.shape
    for name in ("est_valid", "mode"):
        assert np.array_equal(got[:, COL[name]], want[:, COL[name]]), name
    assert np.array_equal(np.isnan(got), np.isnan(want))
    diff = np.abs(np.nan_to_num(got) - np.nan_to_num(want))
    worst = diff.max(axis=0)
    assert worst.max() <= tol, dict(zip(COLUMNS, worst.tolist(), strict=True))


@pytest.fixture(scope="module")
def mixed():
    cfgs = configs()
    return cfgs, batch.run_batch(cfgs, keep_data=True)


# ---------------------------------------------------------------- the kernel vs the reference
def test_every_kernel_lane_follows_the_reference_implementations(mixed):
    cfgs, results = mixed
    modes = set()
    for cfg, got in zip(cfgs, results, strict=True):
        assert unsupported_reason(cfg) is None
        close_to_reference(got.data, reference_run(cfg))
        modes |= set(np.unique(got.column("mode")).tolist())
    assert modes == {0.0, 1.0, 2.0}  # track, hold and search all happen


def test_running_metrics_equal_the_summary_of_the_whole_trajectory(mixed):
    cfgs, results = mixed
    for cfg, got in zip(cfgs, results, strict=True):
        whole = metrics.summarize(
            got.data, np.arange(0, len(got.data), cfg.rates.perception_every),
            control_rate=cfg.rates.control, seed=cfg.seed, world=cfg.world,
            perception_mode=cfg.perception, d_d=cfg.controller.d_d, wall_time=0.0,
            interrupted=False, collisions=None, renderer=None, hold_time=cfg.controller.hold_time,
        ).flat()  # fmt: skip
        for key, value in got.summary.flat().items():
            if key == "wall_time":
                continue
            if isinstance(value, float):
                assert value == pytest.approx(whole[key], rel=1e-11, abs=1e-14), key
            else:
                assert value == whole[key], key


# ---------------------------------------------------------------- lanes are independent
def test_a_lane_gives_the_same_bytes_alone_and_among_1000_others():
    sets = ['perception="noisy"', "duration=2.0", "noise.drop_p=0.2", "noise.latency_frames=1"]
    base = load_scenario("paper_circle", sets)
    rng = random.Random(3)
    others = [
        base.model_copy(update={"seed": 100 + i, "noise": dataclasses.replace(
            base.noise, sigma_d=rng.uniform(0.1, 6.0), drop_p=rng.choice([0.0, 0.3]))})
        for i in range(1000)
    ]  # fmt: skip
    lane = base.model_copy(update={"seed": 7})
    (alone,) = batch.run_batch([lane], keep_data=True)
    crowd = [*others[:500], lane, *others[500:]]
    among = batch.run_batch(crowd, keep_data=True)[500]
    assert same_bits(among.data, alone.data)
    assert without_wall_time(among.summary) == without_wall_time(alone.summary)


@settings(max_examples=4, deadline=None)
@given(st.lists(st.integers(0, len(MIXED) - 1), min_size=1, max_size=5), st.randoms())
def test_lane_results_are_independent_of_batch_composition(picks, rnd):
    cfgs = configs(2.0)
    reference = {i: batch.run_batch([cfgs[i]], keep_data=True)[0].data for i in set(picks)}
    order = list(picks)
    rnd.shuffle(order)
    for i, r in zip(order, batch.run_batch([cfgs[i] for i in order], keep_data=True), strict=True):
        assert same_bits(r.data, reference[i])


# ---------------------------------------------------------------- the Python loop = the kernel
def test_the_python_loop_gives_the_kernels_controller_outputs(mixed, tmp_path):
    """The loop the PyBullet world runs (runner's Python loop: the compiled laws with one lane,
    the perception objects, the world behind its interface), on the model world, against the
    kernel: the same inputs give the same references, torques and modes, bit for bit."""
    cfgs, results = mixed
    for cfg, got in zip(cfgs[:6] + cfgs[-2:], results[:6] + results[-2:], strict=True):
        loop = runner._run_loop(build.build(cfg), tmp_path / cfg.name, False, (), True)
        assert same_bits(loop.data, got.data)
        assert without_wall_time(loop.summary) == without_wall_time(got.summary)


def test_one_lane_laws_follow_the_reference_classes():
    """The wrappers the Python loop uses against control/'s classes on random input streams."""
    rng = np.random.default_rng(8)
    robot = RobotParams()
    for limit, tau in ((None, 0.0), (0.3, 0.0), (0.3, 0.2)):
        gains = SpeedLoopParams(torque_limit=limit, reference_tau=tau)
        ref, got = (
            SpeedController(robot, gains, 1 / 120),
            single.SpeedController(robot, gains, 1 / 120),
        )
        for v_ref, w_ref, v, w in rng.uniform(-2, 2, (500, 4)).tolist():
            assert ref(v_ref, w_ref, v, w) == got(v_ref, w_ref, v, w)
        with pytest.raises(ValueError, match="non-finite"):
            got(math.nan, 0.0, 0.0, 0.0)
    ref_o, got_o = Odometry(robot), single.Odometry(robot)
    for phi_r, phi_l in rng.uniform(-20, 20, (500, 2)).tolist() + [(3.0, 3.0)] * 5:
        # the compiled cos and sin are fdlibm's: within an ulp of the library's
        want = ref_o.update(phi_r, phi_l, 1 / 120)
        assert got_o.update(phi_r, phi_l, 1 / 120) == pytest.approx(want, rel=1e-12, abs=1e-12)
    for ff, turn, fade in ((False, 1.0, 0.0), (True, 1.0, 0.0), (True, 0.3, 0.4)):
        params = FollowerParams(
            d_d=0.8, hold_time=0.3, search_rate=1.2, feedforward=ff,
            feedforward_turn_gain=turn, feedforward_fade=fade,
        )  # fmt: skip
        compare_followers(rng, params)


def compare_followers(rng, params):
    ref_f, got_f = TargetFollower(DIST, ANGLE, params), single.TargetFollower(DIST, ANGLE, params)
    t = 0.0
    for _ in range(3000):
        t += 1 / 30
        seen = rng.random() > 0.3 if rng.random() > 0.02 else False
        x, y = rng.uniform(-1, 4), rng.uniform(-3, 3)
        pose = tuple(rng.uniform(-2, 2, 3).tolist())
        a = ref_f.update(t, x, y, seen, pose)
        b = got_f.update(t, x, y, seen, pose)
        assert ref_f.mode == got_f.mode
        # e_d through hypot: the C library's and CPython's differ in the last bit at times
        assert b == pytest.approx(a, rel=1e-12, abs=1e-15)
        assert (got_f.e_d, got_f.e_phi) == pytest.approx((ref_f.e_d, ref_f.e_phi), nan_ok=True)


def test_the_compiled_table_is_the_scalar_call():
    for ctrl in (DIST, ANGLE):
        lo, hi = ctrl.input_range
        x = np.concatenate([np.random.default_rng(1).uniform(lo - 1, hi + 1, 5000), ctrl.table.x])
        kx, ky, ks, kg = tables(ctrl, ctrl)[:4]
        got = np.array([laws.table(kx, ky, ks, kg, v) for v in x.tolist()])
        assert same_bits(got, np.array([ctrl(float(v)) for v in x.tolist()]))


def test_the_compiled_elementary_functions_are_within_an_ulp_of_cpythons():
    """sin, cos (every range: the reduction by π/2, the library beyond 2¹⁹·π/2), the small
    angles' series, atan2 (every quadrant, signed zeros, infinities) and hypot against CPython's
    ``math``, in units in the last place of the true value."""
    rng = np.random.default_rng(5)
    xs = np.concatenate([
        rng.uniform(-1, 1, 3000) * 10.0 ** rng.integers(-8, 8, 3000),
        [0.0, -0.0, math.pi / 4, -math.pi / 4, math.pi / 2, math.pi, 1e300, -1e300],
    ]).tolist()  # fmt: skip

    def ulp(got: float, want: float) -> float:
        return 0.0 if got == want else abs(got - want) / math.ulp(abs(want) or 1e-300)

    for x in xs:
        sn, cs = laws.sin_cos(x)
        assert ulp(sn, math.sin(x)) <= 1 and ulp(cs, math.cos(x)) <= 1, x
    for d in rng.uniform(-0.2, 0.2, 3000).tolist():
        sn, cs = laws.small_sin_cos(d)
        assert ulp(sn, math.sin(d)) <= 1 and ulp(cs, math.cos(d)) <= 1, d
    special = [0.0, -0.0, 1.0, -1.0, math.inf, -math.inf, 1e-310, 1e308]
    pairs = [(a, b) for a in special for b in special] + rng.normal(0, 3, (3000, 2)).tolist()
    pairs += (rng.normal(0, 1, (500, 2)) * [1e-12, 1e12]).tolist()
    for y, x in pairs:
        got, want = laws.atan2(y, x), math.atan2(y, x)
        assert ulp(got, want) <= 1 and math.copysign(1, got) == math.copysign(1, want), (y, x)
        assert ulp(laws.hypot(x, y), math.hypot(x, y)) <= 1, (x, y)
    for bad in (math.nan,):
        assert math.isnan(laws.atan2(bad, 1.0)) and math.isnan(laws.sin_cos(bad)[0])


def test_errors_and_rk4_follow_the_reference():
    rng = np.random.default_rng(2)
    for x, y in rng.uniform(-5, 5, (2000, 2)).tolist():
        e_d, e_phi = laws.tracking_errors(x, y, 0.5, 0.1)
        want = tracking_errors(x, y, 0.5, 0.1)
        # the compiled hypot and atan2 are within an ulp of CPython's
        assert abs(e_d - want[0]) <= 2 * math.ulp(abs(want[0]) + 0.5)
        assert abs(e_phi - want[1]) <= 2 * math.ulp(math.pi)
    robot = RobotParams(mass=4.0, com_offset=0.08)
    p, s = np.zeros(L.N_P), L.new_state(1)[0]
    pack_robot(p, robot, 240.0, 120.0)
    ref = ReferenceModelWorld(robot, None, (0.3, -0.2, 0.5), 240.0)
    s[L.S_X], s[L.S_Y], s[L.S_TH] = 0.3, -0.2, 0.5
    for tau_r, tau_l in rng.uniform(-0.5, 0.5, (300, 2)).tolist():
        ref.apply(tau_r, tau_l)
        assert laws.apply_torques(p, s, tau_r, tau_l)
        ref.step(2)
        laws.rk4_steps(p, s, 2)
        got = (s[L.S_X], s[L.S_Y], s[L.S_TH], s[L.S_V], s[L.S_W])
        # the stages' cos and sin by small rotations: within ulps of the library's per step
        assert got == pytest.approx((ref.x, ref.y, ref.th, ref.v, ref.w), rel=1e-12, abs=1e-13)
    assert not laws.apply_torques(p, s, math.inf, 0.0)


def test_lane_generators_are_the_runs_own():
    """The kernel's two generators draw what the run's perception and frame-drop stages draw."""
    for seed in (0, 3, 12345):
        perception_rng, noise_rng, _ = build.generators(seed)
        _, stages = load_scenario("paper_circle", ["noise.drop_p=0.2"]).noise.build(noise_rng)
        ours = lane_generators(seed, True, True)
        assert same_bits(ours[0].standard_normal(64), perception_rng.standard_normal(64))
        assert same_bits(ours[1].random(64), stages[0].rng.random(64))
    assert lane_generators(1, False, False) == (None, None)


def test_packing_uses_the_parameter_classes():
    p = np.zeros(L.N_P)
    gains = SpeedLoopParams(torque_limit=0.2)
    pack_speed_loop(p, RobotParams(), gains, 0.01)
    k = SpeedController(RobotParams(), gains, 0.01).constants
    assert p[L.P_KAPPA_V] == k.kappa_v and p[L.P_DECAY_W] == k.decay_w and p[L.P_LIMIT] == 0.2
    pack_follower(p, FollowerParams(d_d=1.5, phi_d=-0.2))
    assert (p[L.P_D_D], p[L.P_PHI_D]) == (1.5, -0.2)


# ---------------------------------------------------------------- what the kernel does not do
def test_configs_the_kernel_lacks_run_through_the_python_loop():
    ok = load_scenario("paper_circle", ["duration=1.0"])
    kf = load_scenario("paper_circle", ["duration=1.0", "filter.enabled=true"])
    jit = load_scenario("paper_circle", ["duration=1.0", "perception=noisy",
                                         "noise.jitter_frames=2.0"])  # fmt: skip
    bad = load_scenario("paper_circle", ["duration=1.0", "noise.image_sigma=4.0"])
    assert unsupported_reason(ok) is None
    assert "Kalman" in unsupported_reason(kf) and "jitter" in unsupported_reason(jit)
    assert "image noise" in unsupported_reason(bad)
    out = batch.run_batch([ok, kf, jit, bad], return_exceptions=True, keep_data=True)
    assert same_bits(out[1].data, runner.run(build.build(kf), keep_trajectory=True).data)
    assert same_bits(out[2].data, runner.run(build.build(jit), keep_trajectory=True).data)
    assert isinstance(out[3], Exception) and "image noise" in str(out[3])
    with pytest.raises(Exception, match="image noise"):
        batch.run_batch([ok, bad])


def test_lanes_of_different_length_and_rates():
    cfgs = [
        load_scenario("paper_circle", ["duration=1.5"]),
        load_scenario("paper_circle", ["duration=2.0", 'perception="noisy"']),
        load_scenario("paper_circle", ["duration=2.0", "rates.perception=30.0",
                                       'perception="noisy"', "noise.drop_p=0.3"]),
    ]  # fmt: skip
    for cfg, r in zip(cfgs, batch.run_batch(cfgs, keep_data=True), strict=True):
        close_to_reference(r.data, reference_run(cfg))


# ---------------------------------------------------------------- trajectory.csv
FLOATS = st.one_of(
    st.floats(allow_nan=True, allow_infinity=True),
    st.floats(-20.0, 20.0),
    st.floats(-1e-10, 1e-10),
    st.integers(-(10**13), 10**13).map(lambda n: n / 2.0 ** st_shift(n)),
)


def st_shift(n: int) -> int:
    return abs(n) % 50


@settings(max_examples=300, deadline=None)
@given(st.lists(st.lists(FLOATS, min_size=24, max_size=24), min_size=1, max_size=8))
def test_compiled_rows_are_the_bytes_python_writes(rows):
    arr = np.array(rows, dtype=float)
    arr[:, COL["est_valid"]] = np.abs(np.nan_to_num(arr[:, COL["est_valid"]])) % 2 // 1
    arr[:, COL["mode"]] = np.abs(np.nan_to_num(arr[:, COL["mode"]])) % 3 // 1
    arr[:, COL["track_id"]] = np.abs(np.nan_to_num(arr[:, COL["track_id"]])) % 1000 // 1 - 1
    assert engine_csv.encode(arr) == "".join(
        engine_csv._PYTHON_ROW % tuple(r) for r in arr.tolist()
    ).encode("ascii")


def test_ties_and_decade_edges_format_as_python_does():
    edge = [
        0.5,
        1.25,
        1e11,
        1e12 - 0.5,
        999999999999.5,
        123456789012.5,
        1e-4,
        9.99999999999949e-5,
        1e-5,
        0.1,
        1 / 3,
        2.0**-20,
        -0.0,
        5e-324,
        1e300,
        2.5e-11,
        1e-11,
        99999999999.95,
    ]
    arr = np.zeros((len(edge), len(COLUMNS)))
    arr[:, 0] = edge
    arr[:, 1] = [-e for e in edge]
    assert engine_csv.encode(arr).decode() == "".join(
        engine_csv._PYTHON_ROW % tuple(r) for r in arr.tolist()
    )


def test_a_lane_turning_too_fast_for_the_series_leaves_the_kernel():
    """At 20 Hz physics a 14 rad/s search turns 0.7 rad per step, beyond the stages' series
    (laws.SMALL_ANGLE): the kernel declines the lane and the batch gives the Python loop's run,
    whose RK4 takes the library's cos and sin there."""
    sets = ["rates.physics=20.0", "rates.control=20.0", "rates.perception=20.0",
            "start.theta=3.1", "controller.search_rate=14.0", "duration=3.0",
            'perception="noisy"', "noise.model_fov=true"]  # fmt: skip
    cfg = load_scenario("paper_circle", sets)
    got, outcome = lanes.run([cfg], DIST, ANGLE)
    assert got == [None] and outcome.summaries == [None]
    result = batch.run_batch([cfg], keep_data=True)[0]
    loop = runner._run_loop(build.build(cfg), None, False, (), True)
    assert same_bits(result.data, loop.data)
    assert np.abs(result.data[:, COL["omega"]]).max() * 0.05 > laws.SMALL_ANGLE
