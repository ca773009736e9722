"""The figures' helpers against hand computations, the step command's two cases against the
torque limit, and that every plot is written (PNG files, not pixel tests)."""

from __future__ import annotations

import dataclasses
import struct

import numpy as np
import pytest

from stereotrack.control.fuzzy import load_fis, shipped_fis_path
from stereotrack.sim.cli import main
from stereotrack.sim.config import load_scenario
from stereotrack.sim.config.load import key_unit
from stereotrack.sim.output.plots import intervals, noise_label, plot_fis, plot_run, running_mean
from stereotrack.sim.results import COLUMNS, RunResult, RunSummary
from stereotrack.sim.step import view_end
from stereotrack.sim.sweep.report import (
    IDENTITY_METRICS,
    REPORT_METRICS,
    UNITS,
    _plot_key,
    axis_label,
)

PNG = b"\x89PNG\r\n\x1a\n"


def assert_png(path):
    data = path.read_bytes()
    assert data[:8] == PNG and len(data) > 10_000, path


def test_running_mean_by_hand():
    t = np.arange(5) * 0.1
    y = np.array([0.0, 3.0, 6.0, 0.0, 3.0])
    # 0.2 s at 0.1 s steps: one sample either side, cut at the ends
    assert running_mean(t, y, 0.2) == pytest.approx([1.5, 3.0, 3.0, 3.0, 1.5])
    assert running_mean(t, y, 0.0) == pytest.approx(y)
    assert running_mean(t[:1], y[:1], 0.2) == pytest.approx([0.0])


def test_intervals_by_hand():
    t = np.array([0.0, 1.0, 2.0, 3.0, 4.0, 5.0])
    assert intervals(t, np.array([0, 1, 1, 0, 0, 1])) == [(1.0, 3.0), (5.0, 6.0)]
    assert intervals(t, np.array([1, 0, 0, 0, 0, 0])) == [(0.0, 1.0)]
    assert intervals(t, np.zeros(6)) == []
    mode = np.array([0, 2, 2, 1, 2, 0])
    assert intervals(t, mode == 2) == [(1.0, 3.0), (4.0, 5.0)]


def test_noise_label_names_what_is_set():
    assert noise_label(load_scenario("paper_circle")) == "no perception noise"
    cfg = load_scenario("paper_circle", ["perception='noisy'", "noise.drop_p=0.1",
                                         "noise.image_sigma=4.0"])  # fmt: skip
    label = noise_label(cfg)
    for part in ("σ_d 0.25 px", "σ_u 0.25 px", "drop p 0.1", "image σ 4 grey levels"):
        assert part in label


def test_view_end():
    assert view_end([0.3, 0.9], 2.0) == pytest.approx(1.8)
    assert view_end([0.3, 0.5], 2.0) == pytest.approx(1.0)
    assert view_end([0.3, None], 2.0) == 2.0
    assert view_end([3.0], 2.0) == 2.0


def _synthetic_run(capture, limit):
    """A made-up 4 s trajectory with hold, search and dropout stretches."""
    n = 480
    t = np.arange(n) / 120
    data = np.zeros((n, len(COLUMNS)))
    col = {c: i for i, c in enumerate(COLUMNS)}
    data[:, col["t"]] = t
    data[:, col["target_x"]], data[:, col["target_y"]] = np.cos(t), np.sin(t)
    data[:, col["robot_x"]], data[:, col["robot_y"]] = 0.8 * np.cos(t), 0.8 * np.sin(t)
    data[:, col["e_d_true"]] = data[:, col["e_d"]] = np.exp(-t)
    data[:, col["tau_r"]] = 0.3 * np.sign(np.sin(200 * t))  # chatter
    data[:, col["tau_l"]] = -data[:, col["tau_r"]]
    data[:, col["est_valid"]] = 1
    data[100:130, col["est_valid"]] = 0
    data[100:140, col["mode"]] = 1
    data[300:360, col["mode"]] = 2
    cfg = load_scenario("paper_circle", [f"controller.torque_limit={limit}"] if limit else [])
    fields = {f.name: None for f in dataclasses.fields(RunSummary)}
    fields.update(lost_events=1, duration=4.0, interrupted=False, world="model",
                  perception_mode="ideal", seed=0, wall_time=0.1, d_d=1.0,
                  capture_time=capture)  # fmt: skip
    return RunResult(cfg, data, RunSummary(**fields))


@pytest.mark.parametrize(("capture", "limit"), [(2.7, 0.35), (None, None)])
def test_run_plots_are_written(tmp_path, capture, limit):
    plot_run(_synthetic_run(capture, limit), tmp_path)
    for name in ("trajectory.png", "errors.png", "controls.png"):
        assert_png(tmp_path / name)


def test_fis_plot_is_written(tmp_path):
    plot_fis(load_fis(shipped_fis_path("angle")), tmp_path / "a.png", {"e_phi": "rad"})
    assert_png(tmp_path / "a.png")


def _csv(path):
    return np.loadtxt(path, delimiter=",", skiprows=1, ndmin=2)


def test_step_writes_both_cases_within_and_beyond_the_limit(tmp_path, capsys):
    out = tmp_path / "step"
    assert main(["step", "--out", str(out), "--torque-limit", "0.2", "--duration", "1"]) == 0
    assert "torque limit 0.2" in capsys.readouterr().out
    unlimited, limited = _csv(out / "step.csv"), _csv(out / "step_limited.csv")
    assert unlimited.shape == limited.shape
    assert np.max(np.abs(limited[:, 5:7])) <= 0.2 + 1e-12
    assert np.max(np.abs(unlimited[:, 5:7])) > 0.2
    assert limited[-1, 2] < unlimited[-1, 2]  # the limited loop is slower to reach v_ref
    assert_png(out / "step.png")


def test_step_uses_the_scenarios_limit_or_none(tmp_path):
    limit = load_scenario("follow_circle").controller.torque_limit
    assert main(["step", "--out", str(tmp_path / "a"), "--duration", "0.5"]) == 0
    assert np.max(np.abs(_csv(tmp_path / "a" / "step_limited.csv")[:, 5:7])) <= limit + 1e-12
    assert load_scenario("paper_circle").controller.torque_limit is None
    b = tmp_path / "b"
    assert main(["step", "--out", str(b), "--scenario", "paper_circle", "--duration", "0.5"]) == 0
    assert (b / "step.csv").exists() and not (b / "step_limited.csv").exists()
    assert_png(b / "step.png")


def test_sweep_axis_labels_carry_units():
    assert key_unit("noise.sigma_d") == "px" and key_unit("controller.torque_limit") == "N·m"
    assert key_unit("seed") is None and key_unit("no.such_key") is None
    assert axis_label("noise.sigma_d", "px") == "noise.sigma_d [px]"
    assert axis_label("noise.drop_p", "-") == "noise.drop_p"
    assert all(UNITS.get(m) for m in ("capture_rate", *REPORT_METRICS, *IDENTITY_METRICS))


def test_sweep_key_plot_is_a_grid(tmp_path):
    """Every metric gets a panel, PLOT_COLUMNS to a row: the image is not a long strip."""
    metrics = ("capture_rate", *REPORT_METRICS, *IDENTITY_METRICS)
    groups = {(s, v): [] for s in ("a", "b") for v in (0.25, 1.0)}
    stats = {m: {g: (1.0 + g[1], 0.5, 2.5) for g in groups} for m in metrics}
    png = tmp_path / "k.png"
    _plot_key(png, "noise.sigma_d", groups, stats)
    assert_png(png)
    width, height = struct.unpack(">II", png.read_bytes()[16:24])  # the PNG's IHDR
    assert width < 1.5 * height
