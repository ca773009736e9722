"""Shared fixtures: running the command line and reading what a run wrote, and people standing
still in the PyBullet world. Tests under ``e2e/`` (whole runs through the command line,
seconds each) are marked ``slow``; ``pytest -m "not slow"`` skips them for a quick check, and
plain ``pytest`` (what CI runs) runs everything."""

from __future__ import annotations

import csv
import math
from pathlib import Path

import numpy as np
import pytest

from stereotrack.sim.cli import main
from stereotrack.sim.results import RunSummary
from stereotrack.sim.worlds.targets import PolylinePath

PROXY = ("--set", "tracker.enabled=false", "--set", 'scene.room.layout="none"',
         "--set", 'scene.human.shape="round"')  # fmt: skip
"""``run`` arguments that turn a follow_* scenario back into the single-target case: the orange
proxy in the white void, found by its colour, no people tracker (what the colour detector and
the single-target stereo pipeline are tested on)."""


@pytest.fixture(scope="session")
def proxy():
    """:data:`PROXY`: a follow_* scenario as the single-target case."""
    return PROXY


def pytest_collection_modifyitems(config, items):
    for item in items:
        if "e2e" in Path(str(item.fspath)).parts:
            item.add_marker(pytest.mark.slow)


@pytest.fixture
def cli():
    """``cli(*args)``: the exit status of ``stereotrack ARGS…`` run in this process."""

    def call(*args) -> int:
        return main([str(a) for a in args])

    return call


def read_trajectory(path: Path) -> dict[str, np.ndarray]:
    """trajectory.csv as {column: array}."""
    with open(path, newline="") as f:
        rows = list(csv.reader(f))
    data = np.array(rows[1:], dtype=float)
    return {name: data[:, i] for i, name in enumerate(rows[0])}


@pytest.fixture
def run():
    """``run(name, out, *args)``: ``stereotrack run NAME --out OUT --no-plots ARGS…``
    → (its RunSummary, {column: array} of its trajectory.csv)."""

    def call(name, out, *args):
        assert main(["run", name, "--out", str(out), "--no-plots", *map(str, args)]) == 0
        return RunSummary.read(out / "summary.json"), read_trajectory(out / "trajectory.csv")

    return call


def standing_path(x: float, y: float, facing: float) -> PolylinePath:
    """A person standing at (x, y) [m] facing ``facing`` [rad] (a path too slow to move)."""
    dx, dy = 1e-4 * math.cos(facing), 1e-4 * math.sin(facing)
    return PolylinePath(waypoints=[(x, y), (x + dx, y + dy)], speed=1e-9, loop=False)


@pytest.fixture(scope="session")
def standing():
    """``standing(x, y, facing)``: a path that keeps a person standing still, facing a way."""
    return standing_path


@pytest.fixture
def refused(capsys):
    """``refused(*args, fragments=(), absent=())``: run ``stereotrack ARGS`` in this process
    and check that it was refused as bad input: exit status 2, exactly one line on stderr,
    starting ``stereotrack: error: `` and holding every fragment, no traceback, and none of
    the ``absent`` paths left behind. Returns the line (the bad-input corpus's check)."""

    def call(*args, fragments=(), absent=()) -> str:
        status = main([str(a) for a in args])
        err = capsys.readouterr().err
        assert status == 2, (status, err)
        assert "Traceback" not in err and err.count("\n") == 1, err
        assert err.startswith("stereotrack: error: "), err
        for fragment in fragments:
            assert str(fragment) in err, (fragment, err)
        for path in absent:
            assert not Path(path).exists(), f"{path} left behind: {err}"
        return err.strip()

    return call
