"""The runner's memory stays flat: a long run keeps nothing per frame (its files are streamed,
its summary folded from running metrics). Measured with tracemalloc's count of the bytes
Python holds, not with timings or the process's RSS."""

from __future__ import annotations

import tracemalloc

import pytest

from stereotrack.sim import runner
from stereotrack.sim.build import build
from stereotrack.sim.config import load_scenario

EARLY, LATE, WINDOW = 30.0, 90.0, 10.0
"""[s] the peaks of the traced size over [EARLY, EARLY + WINDOW) and [LATE, LATE + WINDOW) are
compared: each window spans a whole cycle of the trajectory's row buffer (1,024 control steps,
8.5 s), so the peaks see it full in both, and the caches have warmed by EARLY."""
PER_FRAME = 32
"""[bytes] the bound on growth per perception frame: a kept per-frame record costs more (the
identity history the run used to keep cost about 350 bytes a frame)."""


class TracedPeaks:
    """A run observer: the peak of tracemalloc's traced size over given simulated windows."""

    def __init__(self, windows: list[tuple[float, float]]) -> None:
        self.windows, self.peaks = windows, [0] * len(windows)

    def __call__(self, t: float, truth, est) -> None:
        for i, (a, b) in enumerate(self.windows):
            if a <= t < b:
                self.peaks[i] = max(self.peaks[i], tracemalloc.get_traced_memory()[0])

    def close(self) -> None:
        pass


@pytest.mark.slow
def test_a_people_run_keeps_nothing_per_frame(tmp_path):
    """follow_walker in the model world with noisy perception and the people tracker, with
    people.csv, tracks.csv and trajectory.csv written: from 30 s to 90 s (1,800 perception
    frames, 7,200 control steps) what Python holds grows by less than 32 bytes a frame."""
    cfg = load_scenario(
        "follow_walker",
        ['world="model"', 'perception="noisy"', f"duration={LATE + WINDOW + 1.0}"],
    )
    parts = build(cfg)
    probe = TracedPeaks([(EARLY, EARLY + WINDOW), (LATE, LATE + WINDOW)])
    tracemalloc.start(1)
    try:
        result = runner.run(parts, tmp_path / "run", observers=(probe,))
    finally:
        tracemalloc.stop()
    assert result.summary.identity is not None and (tmp_path / "run" / "people.csv").exists()
    frames = round((LATE - EARLY) * cfg.rates.perception)
    growth = probe.peaks[1] - probe.peaks[0]
    assert growth < PER_FRAME * frames, f"{growth} bytes more over {frames} frames"
