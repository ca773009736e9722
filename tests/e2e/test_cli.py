"""The command line, end to end: runs, outputs, reproducibility, bad input, Ctrl-C."""

import csv
import json
import math
import signal
import subprocess
import sys
import time

import numpy as np
import pytest

from stereotrack.perception.calib import StereoCalibration
from stereotrack.sim.cli import main
from stereotrack.sim.config import load_scenario, scenario_names
from stereotrack.sim.step import continuous_response

REQUIRED_COLUMNS = (
    "t robot_x robot_y robot_theta v omega v_ref omega_ref tau_r tau_l target_x target_y "
    "est_x est_y est_valid e_d e_phi"
).split()
REQUIRED_SUMMARY = (
    "rms_distance_error rms_bearing_error_deg max_distance_error capture_time valid_fraction "
    "lost_events torque_rms collisions perception duration seed wall_time interrupted world "
    "perception_mode renderer"
).split()


def run_cli(*args):
    return main([str(a) for a in args])


def read_csv(path):
    with open(path, newline="") as f:
        rows = list(csv.reader(f))
    return rows[0], np.array(rows[1:], dtype=float)


@pytest.mark.parametrize("world", ["model", "pybullet"])
@pytest.mark.parametrize("name", scenario_names())
def test_every_shipped_scenario_runs(name, world, tmp_path):
    out = tmp_path / name
    extra = []
    if world == "model" and load_scenario(name).perception == "stereo":
        extra = ["--perception", "noisy"]  # the model world renders nothing
    assert run_cli("run", name, "--world", world, "--duration", 2, "--out", out, *extra) == 0
    header, data = read_csv(out / "trajectory.csv")
    assert set(REQUIRED_COLUMNS) <= set(header)
    assert len(data) == 2 * 120 and not any(cell == "" for cell in header)
    summary = json.loads((out / "summary.json").read_text())
    assert set(REQUIRED_SUMMARY) <= set(summary)
    assert summary["interrupted"] is False and summary["world"] == world
    assert summary["collisions"] == (None if world == "model" else 0)
    for plot in ("trajectory.png", "errors.png", "controls.png"):
        assert (out / "plots" / plot).stat().st_size > 10_000
    if world == "pybullet" and name not in ("follow_circle", "follow_crowd", "follow_walker"):
        return  # rendering is slow: same-seed-same-bytes is checked on three rendered ones
    again = tmp_path / "again"
    assert run_cli("run", out / "config.toml", "--out", again, "--no-plots") == 0
    assert (again / "trajectory.csv").read_bytes() == (out / "trajectory.csv").read_bytes()


@pytest.mark.parametrize(
    ("name", "capture_by"),
    [("paper_circle", 15.0), ("paper_rectangle", 15.0)],
)
def test_paper_cases_are_tracked(name, capture_by, tmp_path):
    """The paper's two cases: caught within 15 s, RMS distance error ≤ 0.1 m after capture."""
    out = tmp_path / name
    assert run_cli("run", name, "--world", "model", "--perception", "ideal",
                   "--duration", 60, "--out", out, "--no-plots") == 0  # fmt: skip
    s = json.loads((out / "summary.json").read_text())
    assert s["capture_time"] is not None and s["capture_time"] <= capture_by
    assert s["rms_distance_error"] <= 0.1
    # corners included: once captured the target never leaves the ±0.2 m band again
    assert s["duration"] == pytest.approx(60.0)
    assert s["max_distance_error"] <= 0.2


def test_table_1_sign_in_closed_loop(tmp_path):
    """A target standing to the robot's right (y < 0): the robot turns clockwise toward it."""
    scenario = tmp_path / "right.toml"
    scenario.write_text(
        'name = "right"\n[start]\nx = 0.0\ny = 0.0\ntheta = 0.0\n'
        "[controller]\nd_d = 0.5\n[tracker]\nenabled = false\n"
        '[target]\npath = "polyline"\nwaypoints = [[1.0, -2.0], [1.0, -2.0001]]\nspeed = 0.0001\n'
    )
    out = tmp_path / "out"
    assert run_cli("run", scenario, "--duration", 8, "--out", out, "--no-plots") == 0
    header, data = read_csv(out / "trajectory.csv")
    col = {name: data[:, i] for i, name in enumerate(header)}
    assert col["e_phi"][0] > 0  # Table 1's convention: positive to the right
    assert col["omega"][1:12].max() < -1.0  # ω CCW-positive: the robot turns right at once
    assert col["robot_theta"][-1] < -0.5  # it faces the target (to the right of its start)
    assert abs(col["e_phi_true"][-1]) < math.radians(3)
    assert abs(col["e_d_true"][-1]) < 0.05


def test_same_seed_same_bytes_other_seed_other_bytes(tmp_path):
    def trajectory(seed, name):
        out = tmp_path / name
        assert run_cli("run", "paper_circle", "--perception", "noisy", "--duration", 5,
                       "--seed", seed, "--out", out, "--no-plots") == 0  # fmt: skip
        return (out / "trajectory.csv").read_bytes()

    a, b, c = trajectory(3, "a"), trajectory(3, "b"), trajectory(4, "c")
    assert a == b and a != c


def test_noisy_perception_summary(tmp_path):
    out = tmp_path / "noisy"
    assert run_cli("run", "paper_circle", "--perception", "noisy", "--duration", 20,
                   "--set", "controller.d_d=1.0", "--set", "noise.sigma_d=0.5",
                   "--out", out, "--no-plots") == 0  # fmt: skip
    s = json.loads((out / "summary.json").read_text())
    p = s["perception"]
    assert p["range_rmse"] > 0 and abs(p["range_bias"]) < p["range_rmse"]
    assert p["bearing_rmse_deg"] > 0 and s["valid_fraction"] == 1.0
    assert s["rms_distance_error"] < 0.1  # still tracks at d_d = 1 m


@pytest.mark.parametrize(
    ("args", "needle"),
    [
        (["run", "--bogus"], "unrecognized arguments"),
        (["run", "no_such"], "no_such"),
        (["run", "paper_circle", "--duration", "-3"], "positive"),
        (["run", "paper_circle", "--set", "controller.kpv=-1"], "controller.kpv"),
        (["run", "paper_circle", "--set", "robot.colour=1"], "robot.colour: unknown key"),
        (["run", "paper_circle", "--perception", "stereo"], "perception"),
        (["run", "paper_circle", "--dump-images"], "--world pybullet"),
        (["fis", "nope.fis"], "nope"),
        (["step", "--v-ref", "0", "--omega-ref", "0"], "nothing to step"),
    ],
)
def test_bad_input_exits_2_with_one_line(args, needle, capsys, tmp_path):
    code = run_cli(*args, *(["--out", tmp_path / "o"] if args[0] == "run" else []))
    err = capsys.readouterr().err
    assert code == 2
    assert needle in err and err.count("\n") == 1 and "Traceback" not in err
    assert not (tmp_path / "o").exists()  # nothing written


@pytest.mark.parametrize(
    ("content", "needle"),
    [
        ("duration = [", "not valid TOML"),
        ("[controller]\nd_d = -1.0\n", "controller.d_d"),
        ("[target]\npath = 'circle'\nradius = 'big'\n", "target.radius"),
        ("[controller]\ndistance_fis = 'missing.fis'\n", "controller.distance_fis"),
    ],
)
def test_bad_scenario_file_exits_2(content, needle, tmp_path, capsys):
    bad = tmp_path / "bad.toml"
    bad.write_text(content)
    assert run_cli("run", bad, "--out", tmp_path / "o") == 2
    err = capsys.readouterr().err
    assert needle in err and err.count("\n") == 1
    assert not (tmp_path / "o").exists()


def test_existing_run_is_not_overwritten(tmp_path, capsys):
    out = tmp_path / "run"
    assert run_cli("run", "paper_circle", "--duration", 1, "--out", out, "--no-plots") == 0
    before = (out / "trajectory.csv").read_bytes()
    assert run_cli("run", "paper_circle", "--duration", 2, "--out", out) == 2
    assert "already holds a run" in capsys.readouterr().err
    assert (out / "trajectory.csv").read_bytes() == before


def test_ctrl_c_leaves_a_valid_csv_and_says_interrupted(tmp_path):
    out = tmp_path / "long"
    proc = subprocess.Popen(
        [sys.executable, "-m", "stereotrack.sim.cli", "run", "paper_circle",
         "--duration", "100000", "--out", str(out), "--no-plots"],
        stdout=subprocess.PIPE, stderr=subprocess.PIPE,
    )  # fmt: skip
    deadline = time.monotonic() + 60
    while not (out / "trajectory.csv").exists() or (out / "trajectory.csv").stat().st_size < 1e5:
        assert time.monotonic() < deadline and proc.poll() is None
        time.sleep(0.05)
    proc.send_signal(signal.SIGINT)
    _, err = proc.communicate(timeout=60)
    assert proc.returncode == 130, err
    summary = json.loads((out / "summary.json").read_text())
    assert summary["interrupted"] is True
    header, data = read_csv(out / "trajectory.csv")  # parses: every row complete
    assert len(data) > 100 and data.shape[1] == len(header)
    assert summary["duration"] == pytest.approx(data[-1, 0] + 1 / 120)
    assert np.all(np.diff(data[:, 0]) > 0)


def test_step_command_matches_continuous_loop(tmp_path, capsys):
    out = tmp_path / "step"
    assert run_cli("step", "--out", out) == 0
    printed = capsys.readouterr().out
    assert "rise" in printed and "settling" in printed and "overshoot" in printed
    header, data = read_csv(out / "step.csv")
    assert header == ["t", "v_ref", "v", "omega_ref", "omega", "tau_r", "tau_l"]
    t = data[:, 0]
    v_c, w_c = continuous_response(t, 1.0, 1.0)
    after = t > 0.02
    assert np.max(np.abs(data[after, 2] / v_c[after] - 1)) < 0.02
    assert np.max(np.abs(data[after, 4] / w_c[after] - 1)) < 0.02
    assert (out / "step.png").stat().st_size > 10_000


def test_scenarios_and_fis_commands(capsys):
    assert run_cli("scenarios") == 0
    listing = capsys.readouterr().out
    for name in scenario_names():
        assert name in listing
    assert run_cli("fis", "angle") == 0
    printed = capsys.readouterr().out
    assert "IF e_phi IS NB THEN omega IS PB" in printed


def test_fis_plot(tmp_path):
    png = tmp_path / "d.png"
    assert run_cli("fis", "distance", "--plot", png) == 0
    assert png.stat().st_size > 10_000


def test_follow_circle_in_pybullet(tmp_path):
    """Issue 3's bar: captured, RMS distance error ≤ 0.1 m, lateral slip ≤ 0.05 m/s, no contact."""
    out = tmp_path / "follow"
    assert run_cli("run", "follow_circle", "--world", "pybullet", "--perception", "ideal",
                   "--duration", 40, "--out", out, "--no-plots") == 0  # fmt: skip
    s = json.loads((out / "summary.json").read_text())
    assert s["capture_time"] is not None and s["rms_distance_error"] <= 0.1
    assert s["lateral_slip_max"] <= 0.05 and s["collisions"] == 0


def test_dump_images_and_video(tmp_path):
    """--dump-images writes CONTRACT's dataset layout; --video an mp4 of the left camera."""
    import cv2

    out = tmp_path / "dump"
    assert run_cli("run", "follow_circle", "--duration", 1, "--dump-images", "--video",
                   "--set", "camera.width=160", "--set", "camera.height=120",
                   "--out", out, "--no-plots") == 0  # fmt: skip
    frames = out / "frames"
    n = 30  # 1 s at the 30 Hz camera rate
    for sub in ("left", "right", "disparity", "disparity_preview", "overlay"):
        names = sorted(x.name for x in (frames / sub).iterdir())
        assert names == [f"{i:06d}.png" for i in range(n)], sub
    left = cv2.imread(str(frames / "left" / "000000.png"))
    assert left.shape == (120, 160, 3)
    calib = StereoCalibration.read_opencv_yaml(frames / "calib.yaml")
    assert calib.image_size == (160, 120) and calib.baseline == pytest.approx(0.12)
    assert calib.ndisp == 64  # what the live matcher searched (stereo.matcher.num_disparities)
    header, gt = read_csv(frames / "ground_truth.csv")
    assert header == ["frame", "t", "true_x", "true_y"] and len(gt) == n
    theader, traj = read_csv(out / "trajectory.csv")
    tcol = {name: traj[:, i] for i, name in enumerate(theader)}
    # ground truth is the robot-frame target at each camera frame (every 4th control step)
    assert np.allclose(gt[:, 1], tcol["t"][::4]) and np.allclose(gt[:, 2], tcol["true_x"][::4])
    header, ts = read_csv(frames / "timestamps.csv")
    assert header == ["frame", "t"] and len(ts) == n
    video = cv2.VideoCapture(str(out / "video.mp4"))
    assert int(video.get(cv2.CAP_PROP_FRAME_COUNT)) == n
    assert json.loads((out / "summary.json").read_text())["renderer"] == "tiny"


def test_kalman_filter_switch(tmp_path):
    """filter.enabled smooths noisy estimates in the loop; off is the paper's raw loop."""

    def run(name, *extra):
        out = tmp_path / name
        assert run_cli("run", "paper_circle", "--perception", "noisy", "--duration", 20,
                       "--set", "controller.d_d=1.0", "--set", "noise.sigma_d=1.0",
                       *extra, "--out", out, "--no-plots") == 0  # fmt: skip
        header, data = read_csv(out / "trajectory.csv")
        col = {n: data[:, i] for i, n in enumerate(header)}
        s = json.loads((out / "summary.json").read_text())
        return s, col

    raw, c_raw = run("raw")
    kf, c_kf = run("kf", "--set", "filter.enabled=true")
    assert kf["rms_distance_error"] < 0.1
    after = c_raw["t"] > 5

    def est_err(c):
        return np.sqrt(
            np.mean(((c["est_x"] - c["true_x"]) ** 2 + (c["est_y"] - c["true_y"]) ** 2)[after])
        )

    assert est_err(c_kf) < est_err(c_raw)
    assert kf["torque_rms"] < raw["torque_rms"]


def test_timing_faults_in_the_loop(tmp_path):
    """noise.latency_frames delays the estimates by exactly N camera frames; noise.drop_p
    removes about that fraction of them (any perception mode, here the model world)."""

    def run(name, *extra):
        out = tmp_path / name
        assert run_cli("run", "paper_circle", "--duration", 30, "--set", "controller.d_d=1.0",
                       "--set", "rates.perception=30.0", *extra, "--out", out,
                       "--no-plots") == 0  # fmt: skip
        header, data = read_csv(out / "trajectory.csv")
        return json.loads((out / "summary.json").read_text()), {
            n: data[:, i] for i, n in enumerate(header)
        }

    _, late = run("late", "--set", "noise.latency_frames=3")
    frames = np.arange(0, len(late["t"]), 4)  # camera frames: every 4th control step
    est, truth = late["est_x"][frames], late["true_x"][frames]
    assert np.all(np.isnan(est[:3]))
    assert np.array_equal(est[3:], truth[:-3])  # ideal perception, 3 frames late
    s, _ = run("drops", "--set", "noise.drop_p=0.3")
    n = len(frames)
    assert abs(s["valid_fraction"] - 0.7) < 4 * math.sqrt(0.3 * 0.7 / n)
    assert s["rms_distance_error"] is not None
    # camera-rate jitter J = 3 frames: each update is the truth of a frame 0, 1 or 2 frames
    # old (never newer, never older than ⌊J⌋), mean age 8/9 (perception.noise.Jitter)
    _, jit = run("jitter", "--set", "noise.jitter_frames=3.0")
    est = np.stack([jit["est_x"][frames], jit["est_y"][frames]], axis=1)
    truth = np.stack([jit["true_x"][frames], jit["true_y"][frames]], axis=1)
    ages = []  # (x alone repeats to the last bit once the robot circles in steady state)
    for k in range(1, len(frames)):
        match = [a for a in range(3) if k - a >= 0 and np.array_equal(est[k], truth[k - a])]
        assert match, f"frame {k}: estimate is no recent frame's truth"
        ages.append(match[0])
    assert abs(np.mean(ages) - 8 / 9) < 0.12
    assert 0 < np.mean(ages) and max(ages) == 2


def test_image_noise_needs_rendered_images(capsys, tmp_path):
    assert run_cli("run", "paper_circle", "--set", "noise.image_sigma=4.0",
                   "--out", tmp_path / "x") == 2  # fmt: skip
    assert "image noise" in capsys.readouterr().err
