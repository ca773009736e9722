"""``stereotrack bench``: structure and the figures that are not timings.

Times are never asserted (shared machines are noisy); what is checked is that every figure the
performance issue names is there with its baseline, that each ratio is the stated comparison of
value and baseline, and the parts that do not depend on the clock: the fast fuzzy path agrees
with scikit-fuzzy, every offline pair gives an estimate, memory growth is measured.
"""

from __future__ import annotations

import json
import math

import pytest

from stereotrack.sim.bench import Figure, format_row
from stereotrack.sim.cli import main

REQUIRED = (
    "fuzzy_call", "model_world_rtf", "batch_model_world", "loop_overhead", "offline_pairs_per_s",
    "sweep_scaling", "start_up",
    "memory_peak", "memory_growth",
)  # fmt: skip


def test_figure_pass_rule():
    assert Figure("a", 2.0, 1.0, 2.0, 1.5, "s", "higher", "").meets
    assert not Figure("a", 2.0, 1.0, 2.0, 1.5, "s", "lower", "").meets
    assert not Figure("a", 1.0, 0.0, math.nan, 1.0, "s", "higher", "").meets
    assert "NO" in format_row(Figure("a", 1.0, 1.0, 1.0, 1.1, "s", "higher", ""))
    record = Figure("a", 1.0, 2.0, math.inf, 3.0, "s", "lower", "x").record()
    assert record["ratio"] is None  # JSON has no inf
    assert {"value", "baseline", "ratio", "target", "unit"} <= set(record)


@pytest.mark.slow
def test_bench_quick_json(tmp_path, capsys):
    out = tmp_path / "bench.json"
    assert main(["bench", "--quick", "--json", str(out)]) == 0
    printed = capsys.readouterr().out
    doc = json.loads(out.read_text())
    for name in REQUIRED:
        assert name in doc, name
        assert name in printed
        rec = doc[name]
        for key in ("value", "baseline", "ratio", "target", "unit"):
            assert key in rec, (name, key)
        assert rec["value"] > 0 or name == "memory_growth"
    # each ratio is the comparison it says it is
    assert doc["fuzzy_call"]["ratio"] == pytest.approx(
        doc["fuzzy_call"]["baseline"] / doc["fuzzy_call"]["value"]
    )
    for name in ("loop_overhead", "sweep_scaling", "perception_vs_naive", "offline_pairs_per_s"):
        v, b = doc[name]["value"], doc[name]["baseline"]
        expect = v / b if name in ("loop_overhead", "offline_pairs_per_s") else b / v
        assert doc[name]["ratio"] == pytest.approx(expect)
    assert doc["loop_overhead"]["ratio"] > 1.0  # the loop does more than render
    # not timings: the fast fuzzy path is scikit-fuzzy's answer (to 1e-3 of the output span)
    assert doc["fuzzy_call"]["distance_max_diff_of_span"] < 1e-3
    assert doc["fuzzy_call"]["angle_max_diff_of_span"] < 1e-3
    assert doc["offline_pairs_per_s"]["valid"] == doc["offline_pairs_per_s"]["pairs"] > 0
    assert doc["offline_pairs_per_s"]["naive_valid"] == doc["offline_pairs_per_s"]["pairs"]
    # the faster pipeline is not the less accurate one: range RMSE within 2 cm of the naive
    p = doc["perception_vs_naive"]
    assert p["ours_valid"] == p["naive_valid"] > 0
    assert p["ours_range_rmse_m"] <= p["naive_range_rmse_m"] + 0.02
    assert doc["memory_peak"]["value"] >= doc["memory_peak"]["baseline"] > 0
    assert math.isfinite(doc["memory_growth"]["value"])
