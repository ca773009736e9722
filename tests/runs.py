"""Shared by the end-to-end tests: run a scenario through the CLI and read what it wrote."""

import csv
import json

import numpy as np

from stereotrack.sim.cli import main


def run(name, out, *args):
    """``stereotrack run NAME --out OUT --no-plots ARGS…`` → (summary dict, {column: array})."""
    assert main(["run", name, "--out", str(out), "--no-plots", *map(str, args)]) == 0
    with open(out / "trajectory.csv", newline="") as f:
        rows = list(csv.reader(f))
    data = np.array(rows[1:], dtype=float)
    return json.loads((out / "summary.json").read_text()), {
        name: data[:, i] for i, name in enumerate(rows[0])
    }
