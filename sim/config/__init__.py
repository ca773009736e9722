"""The scenario configuration: the schema (:mod:`.schema`) and how it is read (:mod:`.load`)."""

from stereotrack.sim.config.load import (
    SCENARIO_DIR,
    apply_overrides,
    describe,
    load_scenario,
    parse_override,
    read_toml,
    scenario_description,
    scenario_names,
    scenario_path,
    validate,
)
from stereotrack.sim.config.schema import (
    ControllerConfig,
    FilterConfig,
    NoiseConfig,
    PerceptionName,
    RatesConfig,
    ScenarioConfig,
    StartConfig,
    TargetConfig,
    WorldName,
)
from stereotrack.sim.errors import ConfigError

__all__ = [
    "SCENARIO_DIR",
    "ConfigError",
    "ControllerConfig",
    "FilterConfig",
    "NoiseConfig",
    "PerceptionName",
    "RatesConfig",
    "ScenarioConfig",
    "StartConfig",
    "TargetConfig",
    "WorldName",
    "apply_overrides",
    "describe",
    "load_scenario",
    "parse_override",
    "read_toml",
    "scenario_description",
    "scenario_names",
    "scenario_path",
    "validate",
]
