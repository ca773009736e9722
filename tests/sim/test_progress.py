"""The run's progress bar: on a terminal it knows the run's length (so tqdm shows an ETA) and
moves at least once per simulated second in the Python loop."""

from __future__ import annotations

import tomllib

import pytest

import stereotrack.sim.commands.run as run_command
import stereotrack.sim.runner as runner
from stereotrack.sim.cli import main

MADE: list[Recorder] = []
"""The bars made, in order."""


class Recorder:
    """A stand-in for tqdm that keeps the total and every update."""

    def __init__(self, total=None, **kwargs):
        self.total, self.updates, self.closed = total, [], False
        MADE.append(self)

    def update(self, n=1):
        self.updates.append(n)

    def close(self):
        self.closed = True


def test_the_loop_bar_moves_every_simulated_second_with_a_total(tmp_path, monkeypatch):
    monkeypatch.setattr(runner, "tqdm", Recorder)
    monkeypatch.setattr(run_command, "interactive", lambda: True)
    MADE.clear()
    out = tmp_path / "run"
    # the people tracker runs in the Python loop (the compiled kernel has none)
    assert main(["run", "follow_circle", "--world", "model", "--perception", "noisy",
                 "--duration", "3.5", "--no-plots", "--out", str(out)]) == 0  # fmt: skip
    cfg = tomllib.loads((out / "config.toml").read_text())
    steps = round(cfg["duration"] * cfg["rates"]["control"])
    (bar,) = MADE
    assert bar.total == steps and bar.closed  # a total: tqdm can show the ETA
    assert sum(bar.updates) == pytest.approx(steps, abs=cfg["rates"]["control"])
    assert max(bar.updates) <= cfg["rates"]["control"]  # at most a simulated second apart
    assert len(bar.updates) >= 3
