"""A corpus of bad configuration input, each case with its expected outcome: refused with exit
status 2 and one line that names where the problem is, before anything is written.

The float cases are generated from the schema itself (every float key of every section a
shipped scenario uses, set to NaN, +inf and -inf), so a key added later is covered too."""

from __future__ import annotations

import json
import types
import typing

import pytest

from stereotrack.sim.cli import main
from stereotrack.sim.config.load import _fields, _kinds, known_keys
from stereotrack.sim.config.schema import ScenarioConfig


def _is_float(annotation) -> bool:
    if annotation is float:
        return True
    origin = typing.get_origin(annotation)
    if origin is typing.Annotated:
        return _is_float(typing.get_args(annotation)[0])
    if origin in (typing.Union, types.UnionType):
        args = [a for a in typing.get_args(annotation) if a is not type(None)]
        return len(args) == 1 and _is_float(args[0])
    return False


def float_keys(kinds=(ScenarioConfig,), prefix=()) -> list[str]:
    """Every dotted key of a float in the sections that ``kinds`` hold (the target: circle)."""
    keys = []
    for kind in kinds:
        for name, info in _fields(kind).items():
            if prefix == () and name == "target":
                continue  # a union of path kinds; the circle's keys are added below
            if _is_float(info.annotation):
                keys.append(".".join([*prefix, name]))
            elif _kinds(info.annotation):
                keys += float_keys(_kinds(info.annotation), (*prefix, name))
    return keys


FLOAT_KEYS = [*sorted(set(float_keys())), "target.radius", "target.phase_rate", "target.phase0"]


def test_the_corpus_is_large():
    assert len(FLOAT_KEYS) * 3 >= 250, len(FLOAT_KEYS)
    assert "robot.mass" in FLOAT_KEYS and "noise.sigma_d" in FLOAT_KEYS and "start.x" in FLOAT_KEYS


def refused(capsys, tmp_path, *args) -> str:
    """Run ``stereotrack ARGS``: exit 2, one line on stderr, nothing written; the line."""
    out = tmp_path / "out"
    assert main(["run", *map(str, args), "--out", str(out), "--no-plots"]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "Traceback" not in err, err
    assert err.startswith("stereotrack: error: ")
    assert not out.exists()
    return err


@pytest.mark.parametrize("value", ["nan", "inf", "-inf"])
@pytest.mark.parametrize("key", FLOAT_KEYS)
def test_non_finite_floats_are_refused(key, value, capsys, tmp_path):
    err = refused(capsys, tmp_path, "paper_circle", "--set", f"{key}={value}")
    assert f"--set '{key}={value}': {key}" in err


@pytest.mark.parametrize(
    ("item", "suggestion"),
    [
        ("controller.dd=1", "controller.d_d"),
        ("robot.mas=3", "robot.mass"),
        ("noise.sigmad=1", "noise.sigma_d"),
        ("target.raduis=2", "target.radius"),
        ("durration=3", "duration"),
        ("stereo.matcher.num_disparity=64", "stereo.matcher.num_disparities"),
    ],
)
def test_a_mistyped_key_names_the_set_item_and_the_nearest_key(item, suggestion, capsys, tmp_path):
    err = refused(capsys, tmp_path, "paper_circle", "--set", item)
    assert err.startswith(f"stereotrack: error: --set {item!r}:")
    assert err.endswith(f"unknown key (did you mean {suggestion}?)")


def test_a_mistyped_key_in_a_file_names_the_file(capsys, tmp_path):
    bad = tmp_path / "s.toml"
    bad.write_text('name = "s"\n[controller]\nkpvv = 1.0\n')
    err = refused(capsys, tmp_path, bad)
    assert f"{bad}: controller.kpvv: unknown key (did you mean controller.kpv?)" in err


@pytest.mark.parametrize(
    "name", ["../../escape", "a/b", ".hidden", "x" * 101, "a\u0000b", "tab\there", ""]
)
def test_a_name_that_is_not_a_plain_word_is_refused(name, capsys, tmp_path):
    bad = tmp_path / "s.toml"
    bad.write_text(f"name = {json.dumps(name)}\n")  # a JSON string is a TOML basic string
    err = refused(capsys, tmp_path, bad)
    assert ": name: " in err


def test_deeply_nested_toml_is_one_line(capsys, tmp_path):
    bad = tmp_path / "deep.toml"
    bad.write_text("a = " + "[" * 5000 + "]" * 5000 + "\n")
    err = refused(capsys, tmp_path, bad)
    assert f"{bad}: not valid TOML" in err


def test_known_keys_are_the_schemas():
    assert {"d_d", "kpv", "torque_limit"} <= set(known_keys(["controller"]))
    assert {"radius", "width", "waypoints"} <= set(known_keys(["target"]))


def test_a_key_of_another_path_kind_is_not_suggested_as_itself(capsys, tmp_path):
    err = refused(capsys, tmp_path, "paper_circle", "--set", 'target.path="polyline"',
                  "--set", "target.waypoints=[[1.0,1.0],[3.0,2.0]]")  # fmt: skip
    assert "target.center: unknown key" in err and "did you mean" not in err


@pytest.mark.parametrize("waypoints", ["[[2.0,2.0],[2.0,2.0]]", "[[1.0,1.0],[1.0,1.0],[1.0,1.0]]"])
def test_a_looping_path_of_no_length_is_refused(waypoints, capsys, tmp_path):
    spec = tmp_path / "s.toml"
    spec.write_text('name = "s"\n[target]\npath = "polyline"\n'
                    "waypoints = [[0.0, 0.0], [1.0, 0.0]]\nspeed = 1.0\nloop = true\n")  # fmt: skip
    err = refused(capsys, tmp_path, spec, "--set", f"target.waypoints={waypoints}")
    assert "target.waypoints: a looping path needs two different points or a pause" in err
