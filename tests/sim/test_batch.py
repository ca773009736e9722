"""The batched model world against its independent truth, the single-run engine (runner.run)."""

import json
import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from stereotrack.control.fuzzy import load_fis, shipped_fis_path
from stereotrack.sim import batch, runner
from stereotrack.sim.build import build
from stereotrack.sim.config import load_scenario
from stereotrack.sim.worlds.targets import PolylinePath, RectanglePath

DURATION = 8.0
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
]  # fmt: skip


def configs(duration=DURATION):
    return [load_scenario(name, [*sets, f"duration={duration}"]) for name, sets in MIXED]


def same_bits(a: np.ndarray, b: np.ndarray) -> bool:
    return a.shape == b.shape and np.array_equal(a.view(np.int64), b.view(np.int64))


def without_wall_time(summary) -> dict:
    d = summary if isinstance(summary, dict) else summary.to_json()
    return {k: v for k, v in d.items() if k != "wall_time"}


@pytest.fixture(scope="module")
def mixed(tmp_path_factory):
    root = tmp_path_factory.mktemp("batch")
    cfgs = configs()
    dirs = [root / f"lane{i}" for i in range(len(cfgs))]
    return cfgs, dirs, batch.run_batch(cfgs, dirs)


def test_mixed_batch_equals_single_runs(mixed, tmp_path):
    cfgs, dirs, results = mixed
    modes = set()
    for i, (cfg, got) in enumerate(zip(cfgs, results, strict=True)):
        assert batch.unsupported_reason(cfg) is None
        want = runner.run(build(cfg), tmp_path / f"single{i}")
        assert same_bits(got.data, want.data), f"lane {i}: trajectory differs"
        assert without_wall_time(got.summary) == without_wall_time(want.summary), f"lane {i}"
        for name in ("config.toml", "trajectory.csv"):
            assert (dirs[i] / name).read_bytes() == (tmp_path / f"single{i}" / name).read_bytes()
        on_disk = json.loads((dirs[i] / "summary.json").read_text())
        assert without_wall_time(on_disk) == without_wall_time(want.summary)
        modes |= set(np.unique(got.column("mode")).tolist())
    assert modes == {0.0, 1.0, 2.0}  # track, hold and search all exercised


def test_a_lane_does_not_depend_on_its_neighbours(mixed):
    cfgs, _, results = mixed
    for keep in ([8], [3, 0], [11, 5, 2]):
        alone = batch.run_batch([cfgs[i] for i in keep])
        for i, r in zip(keep, alone, strict=True):
            assert same_bits(r.data, results[i].data)


@settings(max_examples=6, deadline=None)
@given(st.lists(st.integers(0, len(MIXED) - 1), min_size=1, max_size=5), st.randoms())
def test_lane_results_are_independent_of_batch_composition(picks, rnd):
    cfgs = configs(duration=2.0)
    order = list(picks)
    rnd.shuffle(order)
    reference = {i: runner.run(build(cfgs[i])).data for i in set(order)}
    for i, r in zip(order, batch.run_batch([cfgs[i] for i in order]), strict=True):
        assert same_bits(r.data, reference[i])


def test_unsupported_configs_run_singly_and_failures_are_per_lane(tmp_path):
    ok = load_scenario("paper_circle", ["duration=1.0"])
    kf = load_scenario("paper_circle", ["duration=1.0", "filter.enabled=true"])
    bad = load_scenario("paper_circle", ["duration=1.0", "noise.image_sigma=4.0"])
    assert batch.unsupported_reason(ok) is None
    assert "Kalman" in batch.unsupported_reason(kf)
    assert "image noise" in batch.unsupported_reason(bad)
    out = batch.run_batch([ok, kf, bad], return_exceptions=True)
    assert same_bits(out[1].data, runner.run(build(kf)).data)
    assert isinstance(out[2], Exception) and "image noise" in str(out[2])
    assert same_bits(out[0].data, runner.run(build(ok)).data)
    with pytest.raises(Exception, match="image noise"):
        batch.run_batch([ok, bad])


@pytest.mark.parametrize(
    ("override", "reason"),
    [
        ("noise.jitter_frames=2.0", "jitter"),
        ("noise.model_fov=true", "field-of-view"),
        ("scene.crossing.period=3.0", "crossing"),
        ("scene.sidestep.duration=0.5", "sidestep"),
    ],
)
def test_stages_the_engine_lacks_run_singly(override, reason):
    """Stages added after the batch engine fall back to the single runner, exactly."""
    extra = {
        "sidestep": ["scene.sidestep.offset=1.0", "scene.sidestep.ramp=0.2"],
        "crossing": ["scene.crossing.first=0.5"],
    }.get(reason, [])
    cfg = load_scenario("paper_circle", ["duration=1.0", "perception=noisy", override, *extra])
    assert reason in batch.unsupported_reason(cfg)
    (got,) = batch.run_batch([cfg])
    assert same_bits(got.data, runner.run(build(cfg)).data)


def test_lanes_of_different_length_and_rates():
    cfgs = [
        load_scenario("paper_circle", ["duration=1.5"]),
        load_scenario("paper_circle", ["duration=2.0", 'perception="noisy"']),
        load_scenario("paper_circle", ["duration=2.0", "rates.perception=30.0",
                                       'perception="noisy"', "noise.drop_p=0.3"]),
    ]  # fmt: skip
    for cfg, r in zip(cfgs, batch.run_batch(cfgs), strict=True):
        assert same_bits(r.data, runner.run(build(cfg)).data)


def test_exact_math_matches_python():
    rng = np.random.default_rng(5)
    x = np.concatenate([rng.uniform(-5, 5, 20000), rng.uniform(-1e-3, 1e-3, 2000), [0.0, -0.0]])
    y = np.concatenate([rng.uniform(-5, 5, 20000), rng.uniform(-1e3, 1e3, 2000), [0.0, 2.0]])
    assert batch.numerics_match()
    hyp = [math.hypot(a, b) for a, b in zip(x.tolist(), y.tolist(), strict=True)]
    ang = [math.atan2(b, a) for a, b in zip(x.tolist(), y.tolist(), strict=True)]
    assert same_bits(batch.exact_hypot(x, y), np.array(hyp))
    assert same_bits(batch.exact_atan2(y, x), np.array(ang))


def test_fuzzy_lanes_equal_the_scalar_call():
    for name in ("distance", "angle"):
        ctrl = load_fis(shipped_fis_path(name))
        lo, hi = ctrl.input_range
        x = np.concatenate([np.random.default_rng(1).uniform(lo - 1, hi + 1, 5000), ctrl._table.x])
        assert same_bits(ctrl.lanes(x), np.array([ctrl(float(v)) for v in x]))
        with pytest.raises(ValueError, match="NaN"):
            ctrl.lanes(np.array([0.0, math.nan]))


def test_polyline_positions_equal_the_scalar_path():
    t = np.linspace(-3.0, 40.0, 4001)
    for path in (
        RectanglePath(),
        PolylinePath(waypoints=[(0, 0), (1, 2), (3, 1)], speed=0.7, pauses=[0.5, 0, 1], loop=True),
    ):
        xs, ys = path.positions(t)
        want = np.array([path.position(v) for v in t.tolist()])
        assert same_bits(xs, want[:, 0]) and same_bits(ys, want[:, 1])


def test_throughput_helper_reports_robot_seconds():
    robot_seconds, wall = batch.batch_throughput(n_lanes=4, duration=0.5)
    assert robot_seconds == pytest.approx(2.0) and wall > 0
