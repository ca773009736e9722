"""The stereo calibration error of the noise model (``noise.calib_*``) acts in the model world
whether the run follows one target or tracks people: a sweep over it must not show identical
rows because one perception path ignored it."""

from __future__ import annotations

import csv
import math

import pytest

from stereotrack.sim.cli import main

EXACT = ["--set", "noise.sigma_d=0", "--set", "noise.sigma_u=0",
         "--set", "noise.people.footprint_sigma=0"]  # fmt: skip
"""No random error: what is left of the range error is the calibration's."""


def median_range_ratio(scenario: str, scale: float, tmp_path) -> float:
    """Median over the valid estimates of (estimated range) / (true range)."""
    out = tmp_path / f"{scenario}-{scale}"
    args = ["run", scenario, "--world", "model", "--perception", "noisy", "--duration", "6",
            "--no-plots", "--out", str(out), *EXACT,
            "--set", f"noise.calib_baseline_scale={scale}"]  # fmt: skip
    assert main(args) == 0
    with open(out / "trajectory.csv", newline="") as f:
        ratios = sorted(
            math.hypot(float(r["est_x"]), float(r["est_y"]))
            / math.hypot(float(r["true_x"]), float(r["true_y"]))
            for r in csv.DictReader(f)
            if r["est_valid"] == "1" and math.hypot(float(r["true_x"]), float(r["true_y"])) > 0.3
        )
    assert len(ratios) > 100
    return ratios[len(ratios) // 2]


@pytest.mark.parametrize(
    "scenario",
    ["follow_circle", "paper_circle"],
    ids=["people-tracker", "single-target"],
)
def test_a_baseline_error_scales_the_ranges_by_its_inverse(scenario, tmp_path, capsys):
    """A true baseline s·B triangulated with B: disparity s·f·B/Z, estimated range Z/s. The
    tracker's smoothing is the same at every scale, so the ratio to the scale-1 run is 1/s."""
    nominal = median_range_ratio(scenario, 1.0, tmp_path)
    for scale in (0.9, 1.1):
        ratio = median_range_ratio(scenario, scale, tmp_path) / nominal
        assert ratio == pytest.approx(1.0 / scale, rel=2e-3), (scenario, scale)
