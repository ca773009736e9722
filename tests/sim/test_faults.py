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

LIMIT = 100_000
"""[bytes] the file-size limit: about 350 trajectory rows (3 simulated seconds)."""


def _limited():
    signal.signal(signal.SIGXFSZ, signal.SIG_IGN)  # a write past the limit fails (EFBIG)
    resource.setrlimit(resource.RLIMIT_FSIZE, (LIMIT, LIMIT))


@pytest.mark.parametrize(
    "args",
    [
        ["paper_circle", "--duration", "60"],  # the model world's compiled kernel
        ["follow_circle", "--duration", "5", "--set", "tracker.enabled=false"],  # the loop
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
