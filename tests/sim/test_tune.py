"""``stereotrack tune``: the step kernel against the Python step response and the continuous
loop, the costs against closed forms, the swarm on a known optimum, determinism, resume, the
files, and bad input."""

from __future__ import annotations

import json
import math
import tomllib

import numpy as np
import pytest

from stereotrack.control.pd import SpeedLoopParams
from stereotrack.control.robot import RobotParams
from stereotrack.sim import tune
from stereotrack.sim.cli import main
from stereotrack.sim.config import load_scenario
from stereotrack.sim.config.schema import ScenarioConfig
from stereotrack.sim.errors import UsageError
from stereotrack.sim.step import continuous_response, step_response

FILES = ("history.csv", "best.toml", "summary.json", "convergence.png", "evaluations.csv")


def _cfg(**robot) -> ScenarioConfig:
    return ScenarioConfig(robot=RobotParams(**robot))


@pytest.mark.parametrize(
    ("robot", "gains"),
    [
        ({}, SpeedLoopParams()),
        ({"mass": 6.0, "inertia": 0.3}, SpeedLoopParams(kpv=500.0, kdv=3.0, kpw=90.0, kdw=0.5)),
        ({}, SpeedLoopParams(torque_limit=0.35)),  # saturated: the limit's priority rule
    ],
)
def test_a_step_lane_is_the_python_step_response(robot, gains):
    cfg = _cfg(**robot)
    lanes = tune.step_batch(cfg, [SpeedLoopParams(), gains], 0.8, -1.3, 2.0)
    ref = step_response(0.8, -1.3, 2.0, cfg.robot, gains)
    assert lanes.shape == (2, len(ref), 4)
    np.testing.assert_allclose(lanes[1], ref[:, [2, 4, 5, 6]], rtol=0, atol=1e-12)


def test_a_step_lane_follows_the_continuous_closed_loop():
    gains = SpeedLoopParams(kpv=300.0, kdv=20.0, kpw=150.0, kdw=10.0)
    rows = tune.step_batch(_cfg(), [gains], 1.0, 1.0, 2.0)[0]
    t = np.arange(len(rows)) / 120.0
    v_c, w_c = continuous_response(t, 1.0, 1.0, RobotParams(), gains)
    after = t > 0.02  # the continuous jump is spread over the first period
    late = t > 1.0  # the O(h) coupling terms have died out
    for col, cont in ((0, v_c), (1, w_c)):
        assert np.max(np.abs(rows[after, col] - cont[after])) < 5e-3
        assert np.max(np.abs(rows[late, col] - cont[late])) < 1e-7


def test_itae_of_a_first_order_lag_is_its_closed_form():
    # ∫₀ᴰ t·e^{−t/T} dt = T²·(1 − e^{−D/T}(1 + D/T)) → T² for D ≫ T
    big_t, d, rate = 0.2, 3.0, 1200.0
    t = np.arange(round(d * rate) + 1) / rate
    exact = big_t**2 * (1 - math.exp(-d / big_t) * (1 + d / big_t))
    assert tune.itae(t, np.exp(-t / big_t)) == pytest.approx(exact, rel=1e-5)
    assert exact == pytest.approx(big_t**2, rel=1e-5)


def test_the_step_cost_of_a_hand_built_response():
    rate, n, big_t, tau = 1200.0, 3601, 0.2, 0.5
    t = np.arange(n) / rate
    rows = np.empty((n, 4))
    rows[:, 0] = 2.0 * (1 - np.exp(-t / big_t))  # v_ref = 2: the error is normalised
    rows[:, 1] = -0.5 * (1 - np.exp(-t / (2 * big_t)))  # ω_ref = −0.5, T_ω = 2T
    rows[:, 2], rows[:, 3] = tau, -tau
    rows[n // 2 :, 2:] = 0.0
    terms = tune.step_cost_terms(rows, 2.0, -0.5, rate, limit=tau)
    assert terms["itae_v"] == pytest.approx(big_t**2, rel=1e-4)
    t_w, d = 2 * big_t, (n - 1) / rate
    itae_w = t_w**2 * (1 - math.exp(-d / t_w) * (1 + d / t_w))  # the finite horizon
    assert terms["itae_w"] == pytest.approx(itae_w, rel=1e-4)
    held = (n // 2) / rate  # torques held over each period
    assert terms["effort"] == pytest.approx(2 * tau**2 * held, rel=1e-12)
    assert terms["saturated"] == pytest.approx(held, rel=1e-12)
    expected = big_t**2 + itae_w + tune.W_TORQUE * terms["effort"] + tune.W_SAT * held
    assert terms["J"] == pytest.approx(expected, rel=1e-3)
    rows[5, 0] = math.nan
    assert tune.step_cost_terms(rows, 2.0, -0.5, rate, None)["J"] == tune.FAILED


def _sphere(optimum: dict[str, float]) -> tune.Problem:
    params = (tune.Param("a.x", -2.0, 3.0), tune.Param("a.y", 0.1, 10.0))

    def evaluate(cands):
        return [sum((c[k] - optimum[k]) ** 2 for k in optimum) for c in cands]

    return tune.Problem(
        "synthetic", params, evaluate, {"a.x": 0.0, "a.y": 1.0}, "a guess",
        lambda: evaluate([{"a.x": 0.0, "a.y": 1.0}])[0], {}, "",
    )  # fmt: skip


def test_the_swarm_finds_a_known_optimum(tmp_path):
    optimum = {"a.x": 1.3, "a.y": 0.7}
    got = tune.optimise(
        _sphere(optimum), tmp_path / "o", seed=1, population=16, generations=40, plot=False
    )
    best = got.summary["best"]
    assert best["a.x"] == pytest.approx(1.3, abs=3e-3)
    assert best["a.y"] == pytest.approx(0.7, abs=3e-3)
    assert got.summary["baseline"]["rank"] > 1 and got.summary["evaluations"] == 16 * 40
    hist = np.loadtxt(tmp_path / "o" / "history.csv", delimiter=",", skiprows=1)
    assert np.all(np.diff(hist[:, 1]) <= 0)  # best so far never rises


def test_the_swarm_beats_the_papers_gains_on_the_step_cost(tmp_path):
    out = tmp_path / "pd"
    assert main(["tune", "pd", "--generations", "4", "--population", "8", "--out", str(out)]) == 0
    s = json.loads((out / "summary.json").read_text())
    assert s["best_cost"] < s["baseline"]["cost"]
    paper = SpeedLoopParams()
    assert s["baseline"]["values"]["controller.kpv"] == paper.kpv
    again = tune.step_batch(ScenarioConfig(), [paper], 1.0, 1.0, 2.0)[0]
    cost = tune.step_cost_terms(again, 1.0, 1.0, 120.0, None)["J"]
    assert s["baseline"]["cost"] == cost  # the paper's cost is this response's
    header = (out / "history.csv").read_text().splitlines()[0].split(",")
    assert header == ["generation", "best_cost", "mean_cost", *tune.PD_KEYS]
    best = tomllib.loads((out / "best.toml").read_text())
    cfg = load_scenario("paper_circle", [f"{k}={v!r}" for k, v in best.items()])
    assert cfg.controller.kpv == best["controller.kpv"] == s["best"]["controller.kpv"]
    assert (out / "convergence.png").read_bytes()[:4] == b"\x89PNG"


def _files(out):
    return {name: (out / name).read_bytes() for name in FILES}


def test_the_same_seed_gives_the_same_bytes_and_a_resumed_run_the_same_files(tmp_path):
    args = ["tune", "pd", "--population", "6", "--duration", "0.5", "--set", "robot.mass=4.0"]
    a, b, c, d = (tmp_path / n for n in "abcd")
    assert main([*args, "--generations", "4", "--out", str(a)]) == 0
    assert main([*args, "--generations", "4", "--out", str(b)]) == 0
    assert _files(a) == _files(b)
    assert main([*args, "--generations", "1", "--out", str(c)]) == 0
    assert main([*args, "--generations", "4", "--out", str(c)]) == 0  # resumed
    assert _files(c) == _files(a)
    assert main([*args, "--generations", "4", "--seed", "1", "--out", str(d)]) == 0
    assert _files(d)["evaluations.csv"] != _files(a)["evaluations.csv"]


def test_a_resumed_run_replays_without_evaluating(tmp_path):
    problem = _sphere({"a.x": 0.5, "a.y": 2.0})
    tune.optimise(problem, tmp_path / "r", seed=3, population=5, generations=2, plot=False)
    calls = []
    evaluate = problem.evaluate
    problem.evaluate = lambda c: calls.append(len(c)) or evaluate(c)
    got = tune.optimise(problem, tmp_path / "r", seed=3, population=5, generations=3, plot=False)
    assert calls == [5] and got.ran == 1
    with pytest.raises(UsageError, match="seed = 3"):
        tune.optimise(problem, tmp_path / "r", seed=4, population=5, generations=3, plot=False)
    with pytest.raises(UsageError, match="already holds 3 generations"):
        tune.optimise(problem, tmp_path / "r", seed=3, population=5, generations=2, plot=False)


def test_tune_follow_end_to_end(tmp_path, capsys):
    out = tmp_path / "f"
    args = [
        "tune", "follow", "paper_circle", "--params", "controller.kpv,controller.d_d=0:0.5",
        "--set", "duration=2.0", "--seeds", "2", "--generations", "2", "--population", "3",
        "--out", str(out),
    ]  # fmt: skip
    assert main(args) == 0
    s = json.loads((out / "summary.json").read_text())
    assert s["settings"]["seeds"] == 2 and s["evaluations"] == 6
    assert s["baseline"]["values"] == {"controller.kpv": 218.0, "controller.d_d": 0.0}
    assert 217.9 / 4 <= s["best"]["controller.kpv"] <= 218.0 * 4
    best = tomllib.loads((out / "best.toml").read_text())
    load_scenario("paper_circle", [f"{k}={v!r}" for k, v in best.items()])
    assert "the scenario's values: cost" in capsys.readouterr().out


def test_the_follow_cost_of_summaries():
    class S:
        duration, valid_fraction, identity = 10.0, 0.75, None
        capture_time, rms_distance_error, rms_bearing_error_deg = 2.0, 0.05, 5.0

    assert tune.follow_cost(S) == pytest.approx(0.5 + 0.5 + 0.2 + tune.W_LOST * 0.25)
    S.capture_time = None
    assert tune.follow_cost(S) == pytest.approx(tune.NEVER + tune.W_LOST * 0.25)


@pytest.mark.parametrize(
    ("args", "says"),
    [
        (["follow", "paper_circle", "--params", "controller.nope"], "controller.nope: unknown key"),
        (["follow", "paper_circle", "--params", "controller.kpv=3:1"], "lower bound must be below"),
        (["follow", "paper_circle", "--params", "controller.kpv=1:x"], "two finite numbers"),
        (["follow", "paper_circle", "--params", "world"], "world: its value 'model' is not a"),
        (["follow", "paper_circle", "--params", "controller.d_d"], "d_d: its value is 0"),
        (["follow", "paper_circle", "--params", "controller.torque_limit"], "give bounds"),
        (["follow", "paper_circle", "--params", "controller.kpv=-5:1"], "greater than 0"),
        (["follow", "nowhere", "--params", "controller.kpv"], "not a shipped scenario"),
        (["pd", "--set", "target.radius=2.0"], "only robot.*, rates.*"),
        (["pd", "--set", "robot.mass=-1.0"], "robot.mass"),
        (["pd", "--population", "0"], "--population"),
        (["pd", "--v-ref", "0", "--omega-ref", "0"], "nothing to step"),
    ],
)
def test_bad_input_is_one_line_and_exit_2(tmp_path, capsys, args, says):
    assert main(["tune", *args, "--out", str(tmp_path / "x")]) == 2
    err = capsys.readouterr().err
    assert says in err and err.count("\n") == 1
    assert not (tmp_path / "x").exists()
