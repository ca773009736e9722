"""Faults of the machine, not of the input: a full disk (here a file-size limit, which fails a
write the same way and needs no privileges) ends with one line naming the file, and leaves
whole rows only and no temporary files."""

from __future__ import annotations

import csv
import resource
import signal
import subprocess
import sys

import pytest

from stereotrack.sim.results import COLUMNS

LIMIT = 300_000
"""[bytes] the file-size limit: about a thousand trajectory rows (8.5 simulated seconds)."""


def _limited(limit: int = LIMIT):
    signal.signal(signal.SIGXFSZ, signal.SIG_IGN)  # a write past the limit fails (EFBIG)
    resource.setrlimit(resource.RLIMIT_FSIZE, (limit, limit))


@pytest.mark.parametrize(
    "args",
    [
        ["paper_circle", "--duration", "60"],  # the model world's compiled kernel
        ["follow_circle", "--duration", "10", "--set", "tracker.enabled=false"],  # the loop
    ],
    ids=["model", "pybullet"],
)
def test_a_full_disk_leaves_whole_rows_and_one_line(args, tmp_path):
    out = tmp_path / "run"
    proc = subprocess.run(
        [sys.executable, "-m", "stereotrack.sim.cli", "run", *args, "--out", str(out),
         "--no-plots"], capture_output=True, text=True, preexec_fn=_limited, timeout=600,
    )  # fmt: skip
    lines = [x for x in proc.stderr.splitlines() if not x.startswith("pybullet build time")]
    assert proc.returncode == 1 and "Traceback" not in proc.stderr, proc.stderr
    assert lines == [f"stereotrack: error: {out / 'trajectory.csv'}: File too large"]
    with open(out / "trajectory.csv", newline="") as f:
        rows = list(csv.reader(f))
    assert rows[0] == list(COLUMNS) and len(rows) > 100
    assert all(len(r) == len(COLUMNS) for r in rows)  # no torn last row
    assert [float(r[0]) for r in rows[1:4]] == pytest.approx([0.0, 1 / 120, 2 / 120])
    assert not list(out.glob("*.tmp")) and not (out / "summary.json").exists()


def test_a_texture_that_cannot_be_written_is_one_line(tmp_path):
    """The rendered world writes its textures at start: a full disk there is one line naming
    the image, not the renderer's "Error loading texture" traceback."""
    proc = subprocess.run(
        [sys.executable, "-m", "stereotrack.sim.cli", "run", "follow_circle", "--duration", "1",
         "--out", str(tmp_path / "run"), "--no-plots"], capture_output=True, text=True,
        preexec_fn=lambda: _limited(50_000), timeout=600,
    )  # fmt: skip
    last = proc.stderr.strip().splitlines()[-1]
    assert proc.returncode == 1 and "Traceback" not in proc.stderr, proc.stderr
    assert last.startswith("stereotrack: error: ") and ".png: cannot write the image" in last


@pytest.mark.parametrize("suffix", [".npy", ".pfm"])
def test_a_disparity_map_that_does_not_fit_is_one_line_and_no_file(suffix, tmp_path):
    import cv2
    import numpy as np

    rng = np.random.default_rng(0)
    left = rng.integers(0, 255, (240, 320, 3), dtype=np.uint8)
    cv2.imwrite(str(tmp_path / "l.png"), left)
    cv2.imwrite(str(tmp_path / "r.png"), np.roll(left, -5, axis=1))
    out = tmp_path / f"d{suffix}"
    proc = subprocess.run(
        [sys.executable, "-m", "stereotrack.sim.cli", "disparity", str(tmp_path / "l.png"),
         str(tmp_path / "r.png"), "--out", str(out)], capture_output=True, text=True,
        preexec_fn=lambda: _limited(20_000), timeout=300,
    )  # fmt: skip
    assert proc.returncode == 1 and "Traceback" not in proc.stderr, proc.stderr
    assert proc.stderr.strip().splitlines()[-1] == f"stereotrack: error: {out}: File too large"
    assert not out.exists() and not list(tmp_path.glob("*.tmp"))


def test_a_full_disk_stops_a_sweep_with_one_line_and_it_resumes(tmp_path):
    """A sweep whose runs cannot write their trajectories stops at the first (the others would
    fail the same way) with one line naming the file, exit status 1, a results.csv of whole
    rows and no temporary files; run again with room, it finishes every run."""
    spec = tmp_path / "small.toml"
    spec.write_text(
        'scenario = "paper_circle"\nworld = "model"\nperception = "noisy"\nduration = 30.0\n'
        'seeds = [0, 1]\n\n[grid]\n"noise.sigma_d" = [0.25, 1.0]\n',
        encoding="utf-8",
    )
    out = tmp_path / "sweep"
    command = [sys.executable, "-m", "stereotrack.sim.cli", "sweep", str(spec), "--out", str(out)]
    proc = subprocess.run(command, capture_output=True, text=True, preexec_fn=_limited,
                          timeout=600)  # fmt: skip
    lines = [x for x in proc.stderr.splitlines() if not x.startswith("pybullet build time")]
    assert proc.returncode == 1 and "Traceback" not in proc.stderr, proc.stderr
    assert len(lines) == 1 and lines[0].startswith(f"stereotrack: error: {out}")
    assert lines[0].endswith("trajectory.csv: File too large")
    with open(out / "results.csv", newline="") as f:
        rows = list(csv.reader(f))
    assert rows and all(len(r) == len(rows[0]) for r in rows)
    assert not list(out.rglob("*.tmp"))
    again = subprocess.run(command, capture_output=True, text=True, timeout=600)
    assert again.returncode == 0, again.stderr
    with open(out / "results.csv", newline="") as f:
        done = list(csv.DictReader(f))
    assert len(done) == 4 and all(r["status"] == "ok" for r in done)
