"""Strict scenario validation: unknown keys, wrong types, out-of-range values name file and key."""

import dataclasses
import inspect
from pathlib import Path

import pytest

from stereotrack.sim.config import (
    ConfigError,
    ScenarioConfig,
    apply_overrides,
    load_scenario,
    scenario_names,
    validate,
)
from stereotrack.sim.config.schema import (
    ControllerConfig,
    FilterConfig,
    NoiseConfig,
    RatesConfig,
    StartConfig,
    TrackerConfig,
)
from stereotrack.sim.results import COLUMNS, TRAJECTORY, RunSummary, markdown_table


def test_shipped_scenarios_validate():
    assert {"paper_circle", "paper_rectangle"} <= set(scenario_names())
    for name in scenario_names():
        cfg = load_scenario(name)
        assert cfg.name == name and cfg.description


def test_paper_initial_conditions():
    c = load_scenario("paper_circle")
    assert (c.start.x, c.start.y, c.start.theta) == (-0.5, 0.0, 0.0)
    assert (c.controller.d_d, c.controller.phi_d) == (0.0, 0.0)
    r = load_scenario("paper_rectangle")
    assert (r.start.x, r.start.y, r.start.theta) == (-0.5, 1.0, 0.0)
    assert r.target.corner == (0.0, 0.0)


@pytest.mark.parametrize(
    ("raw", "key", "reason"),
    [
        ({"controler": {}}, "controler", "unknown key"),
        ({"controller": {"d_dd": 1.0}}, "controller.d_dd", "unknown key"),
        ({"duration": "long"}, "duration", "valid number"),
        ({"duration": -1.0}, "duration", "greater than 0"),
        ({"seed": 1.5}, "seed", "valid integer"),
        ({"robot": {"mass": 0.0}}, "robot.mass", "greater than 0"),
        ({"target": {"path": "circle", "radius": -3.0}}, "target.radius", "greater than 0"),
        ({"target": {"path": "spiral"}}, "target", "spiral"),
        ({"rates": {"physics": 240.0, "control": 100.0}}, "rates.physics", "whole multiple"),
        ({"world": "mars"}, "world", "'model'"),
        ({"target": {"radius": 3.0}}, "target.path", "missing"),
    ],
)
def test_bad_values_name_file_and_key(raw, key, reason):
    with pytest.raises(ConfigError) as info:
        validate(raw, "my.toml")
    msg = str(info.value)
    assert msg.startswith(f"my.toml: {key}: ") and reason in msg and "\n" not in msg


def test_resolved_config_round_trips(tmp_path):
    cfg = load_scenario("paper_rectangle", ["controller.torque_limit=1.5", "seed=7"])
    path = tmp_path / "config.toml"
    path.write_text(cfg.to_toml())
    again = load_scenario(str(path))
    assert again == cfg and again.controller.torque_limit == 1.5 and again.seed == 7


def test_overrides_are_typed_and_nested():
    raw = apply_overrides(
        {"target": {"path": "circle"}},
        ["controller.d_d=1.5", "world=model", "target.center=[2, 3]"],
    )
    assert raw == {
        "controller": {"d_d": 1.5},
        "world": "model",
        "target": {"path": "circle", "center": [2, 3]},
    }
    assert ScenarioConfig.model_validate(raw).target.center == (2.0, 3.0)


def test_malformed_override():
    with pytest.raises(ConfigError, match="KEY=VALUE"):
        apply_overrides({}, ["controller.d_d"])


def test_unknown_scenario_lists_the_shipped_ones():
    with pytest.raises(ConfigError, match="paper_circle"):
        load_scenario("no_such_scenario")


def test_the_documented_trajectory_columns_are_the_written_ones():
    """docs/formats.md's trajectory table is generated from the column definitions."""
    doc = (Path(__file__).parents[2] / "docs" / "formats.md").read_text(encoding="utf-8")
    start = doc.index("<!-- trajectory columns")
    table = doc[doc.index("\n", start) + 1 : doc.index("<!-- end of trajectory columns")]
    assert table.strip() == markdown_table()
    assert [c.name for c in TRAJECTORY] == list(COLUMNS)


def test_every_summary_field_is_documented():
    doc = (Path(__file__).parents[2] / "docs" / "formats.md").read_text(encoding="utf-8")
    for name in RunSummary(**{f: None for f in RunSummary.__dataclass_fields__}).flat():
        assert f"| `{name}` |" in doc, name


def test_the_schema_repeats_no_parameter_of_the_classes_it_composes():
    """The scenario schema declares only what belongs to the run itself; every domain
    parameter (its default, unit, rule) is declared once, by the class of the module that uses
    it, and no parameter is declared by two of the classes a section is composed of."""
    own = {
        cls: set(inspect.get_annotations(cls))
        for cls in (
            StartConfig, RatesConfig, ControllerConfig, NoiseConfig, FilterConfig, TrackerConfig
        )
    }  # fmt: skip
    assert own == {
        StartConfig: {"x", "y", "theta"},
        RatesConfig: {"physics", "control", "perception"},
        ControllerConfig: {"distance_fis", "angle_fis", "kind"},
        NoiseConfig: {"model_fov", "people"},
        FilterConfig: {"enabled"},
        TrackerConfig: {"enabled", "identity", "appearance"},
    }
    for cls in (ControllerConfig, NoiseConfig, FilterConfig, TrackerConfig):
        declared = [n for base in cls.__mro__ for n in inspect.get_annotations(base)]
        assert len(declared) == len(set(declared)), cls
    local = {StartConfig, RatesConfig, ControllerConfig, NoiseConfig, FilterConfig, TrackerConfig}
    for name, field in ScenarioConfig.model_fields.items():
        kind = field.annotation
        if isinstance(kind, type) and dataclasses.is_dataclass(kind) and kind not in local:
            assert kind.__module__ != "stereotrack.sim.config.schema", name
