"""A sweep spec (TOML): the scenario(s), optional ``world``/``perception``/``duration``
overrides, the ``seeds`` and a ``[grid]`` of dotted config keys (the keys ``run --set`` takes),
each with a list of values; the sweep is the cartesian product scenario × grid × seed, in that
order. Every run's resolved config is validated before anything runs."""

from __future__ import annotations

import difflib
import hashlib
import itertools
import math
import re
from dataclasses import dataclass
from pathlib import Path
from typing import Any, get_args

import tomli_w

from stereotrack.sim.config import ConfigError, ScenarioConfig, load_scenario, read_toml
from stereotrack.sim.config.schema import PerceptionName, WorldName

SPEC_KEYS = ("scenario", "world", "perception", "duration", "seeds", "grid")


@dataclass(frozen=True)
class SweepSpec:
    """A validated sweep spec; ``grid`` keeps the file's key order."""

    path: Path
    scenarios: tuple[str, ...]
    seeds: tuple[int, ...]
    grid: dict[str, list[Any]]
    fixed: dict[str, Any]  # world / perception / duration overrides


@dataclass(frozen=True)
class RunPlan:
    """One run: where it goes and its fully resolved config (picklable)."""

    index: int
    scenario: str
    seed: int
    params: dict[str, Any]  # swept key → value
    config: ScenarioConfig
    folder: Path


def _fail(path: Path, key: str, reason: str) -> ConfigError:
    return ConfigError(f"{path}: {key}: {reason}")


def load_spec(path: Path | str) -> SweepSpec:
    """Read and strictly validate a sweep spec; problems are ``file: key: reason``."""
    path = Path(path)
    raw = read_toml(path)
    for key in raw:
        if key not in SPEC_KEYS:
            near = difflib.get_close_matches(key, SPEC_KEYS, n=1, cutoff=0.6)
            hint = f"did you mean {near[0]}? " if near else ""
            raise _fail(path, key, f"unknown key ({hint}expected one of {', '.join(SPEC_KEYS)})")
    scen = raw.get("scenario")
    if scen is None:
        raise _fail(path, "scenario", "missing (a scenario name or path, or a list of them)")
    scenarios = [scen] if isinstance(scen, str) else scen
    if not isinstance(scenarios, list) or not scenarios:
        raise _fail(path, "scenario", f"expected a name or a non-empty list, got {scen!r}")
    for s in scenarios:
        if not isinstance(s, str):
            raise _fail(path, "scenario", f"expected names or paths (strings), got {s!r}")
    # relative scenario paths are taken from the spec's folder when they exist there
    scenarios = [str(path.parent / s) if (path.parent / s).is_file() else s for s in scenarios]
    fixed: dict[str, Any] = {}
    for key, choices in (("world", get_args(WorldName)), ("perception", get_args(PerceptionName))):
        if key in raw:
            if raw[key] not in choices:
                raise _fail(path, key, f"one of {', '.join(choices)}, got {raw[key]!r}")
            fixed[key] = raw[key]
    if "duration" in raw:
        d = raw["duration"]
        if isinstance(d, bool) or not isinstance(d, int | float) or not (0 < d < math.inf):
            raise _fail(path, "duration", f"a positive number of seconds, got {d!r}")
        fixed["duration"] = float(d)
    seeds = raw.get("seeds", [0])
    if not isinstance(seeds, list) or not seeds:
        raise _fail(path, "seeds", f"a non-empty list of whole numbers >= 0, got {seeds!r}")
    for s in seeds:
        if isinstance(s, bool) or not isinstance(s, int) or s < 0:
            raise _fail(path, "seeds", f"whole numbers >= 0, got {s!r}")
    if len(set(seeds)) != len(seeds):
        raise _fail(path, "seeds", f"repeated seed in {seeds!r}")
    grid = raw.get("grid", {})
    if not isinstance(grid, dict):
        raise _fail(path, "grid", "a table of dotted config keys, each a list of values")
    for key, values in grid.items():
        where = f"grid.{key}"
        if isinstance(values, dict):
            raise _fail(path, where, 'quote dotted keys ("noise.sigma_d" = [...]), not a table')
        if not isinstance(values, list):
            raise _fail(path, where, f"a list of values, got {values!r}")
        if not values:
            raise _fail(path, where, "empty list (give at least one value)")
        if not key or any(not part.strip() for part in key.split(".")):
            raise _fail(path, f"grid.{key!r}", "not a dotted config key such as noise.sigma_d")
        shown = [toml_value(v) for v in values]
        repeated = sorted({v for v in shown if shown.count(v) > 1})
        if repeated:  # the same runs twice, counted twice in the report's statistics
            twice = ", ".join(repeated)
            raise _fail(path, where, f"repeated value {twice} in {toml_value(values)}")
        if key in ("seed", *fixed):
            raise _fail(path, where, f"set {key!r} at the top level of the spec, not in [grid]")
    spec = SweepSpec(path, tuple(scenarios), tuple(seeds), dict(grid), fixed)
    for s in spec.scenarios:  # a bad scenario or a bad grid value, named by its key
        base = overrides(spec.fixed)
        try:
            load_scenario(s, base)
        except ConfigError as exc:
            if str(exc).startswith("--set "):  # the spec's world/perception/duration: its key
                raise ConfigError(f"{path}: {re.sub(r'^--set .*?: ', '', str(exc))}") from None
            raise _fail(path, "scenario", str(exc)) from None
        for key, values in spec.grid.items():
            for v in values:
                try:
                    load_scenario(s, [*base, *overrides({key: v})])
                except ConfigError as exc:
                    # the item is the grid's, named already: keep the key and the reason
                    reason = re.sub(r"^--set '[^']*': ", "", str(exc))
                    raise _fail(path, f"grid.{key} = {toml_value(v)}", reason) from None
    return spec


def toml_value(value: Any) -> str:
    """A value as one line of TOML (what ``--set`` parses back)."""
    if isinstance(value, list):
        return "[" + ", ".join(map(toml_value, value)) + "]"
    if isinstance(value, dict):
        return "{" + ", ".join(f"{_toml_key(k)} = {toml_value(v)}" for k, v in value.items()) + "}"
    return tomli_w.dumps({"v": value}).partition("=")[2].strip()


def _toml_key(key: str) -> str:
    return key if key and all(c.isalnum() or c in "-_" for c in key) else toml_value(key)


def overrides(values: dict[str, Any]) -> list[str]:
    """``--set`` items for dotted keys → values."""
    return [f"{k}={toml_value(v)}" for k, v in values.items()]


def slug(scenario: str) -> str:
    stem = Path(scenario).stem if scenario.endswith(".toml") else scenario
    return "".join(c if c.isalnum() or c in "-_" else "_" for c in stem)


def plan(spec: SweepSpec, out: Path) -> list[RunPlan]:
    """Every run of the sweep (scenario × grid × seed), each config resolved and validated."""
    keys = list(spec.grid)
    plans = []
    combos = list(itertools.product(*spec.grid.values()))
    for scenario, combo, seed in itertools.product(spec.scenarios, combos, spec.seeds):
        params = dict(zip(keys, combo, strict=True))
        items = overrides({**spec.fixed, **params, "seed": seed})
        try:
            cfg = load_scenario(scenario, items)
        except ConfigError as exc:
            where = ", ".join(f"{k}={toml_value(v)}" for k, v in params.items())
            raise _fail(spec.path, f"grid ({where})", str(exc)) from None
        digest = hashlib.sha256(cfg.to_toml().encode()).hexdigest()[:8]
        index = len(plans)
        folder = out / f"{index:04d}-{slug(scenario)}-{digest}"
        plans.append(RunPlan(index, scenario, seed, params, cfg, folder))
    return plans
