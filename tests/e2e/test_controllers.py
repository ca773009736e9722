"""Controllers of your own (``controller.kind = "module:Class"``) through the command line: the
paper's controller behind the same interface drives the robot as the built-in one does, a
user's class with its own generator gives the same bytes for the same seed, and what it raises
or returns wrong stops the run with one line naming it."""

from __future__ import annotations

import csv
import sys
import textwrap

import numpy as np
import pytest

USER = textwrap.dedent(
    """
    import math

    class Pursuit:
        '''Drive at the target: v from the range, ω from the bearing, a little dither.'''

        def __init__(self, config, rng):
            self.d_d = config.controller.d_d
            self.rng = rng

        def __call__(self, obs):
            if not obs.valid:
                return 0.0, 0.5
            r, a = math.hypot(obs.x, obs.y), math.atan2(obs.y, obs.x)
            return 1.2 * (r - self.d_d), 2.0 * a + 0.01 * self.rng.standard_normal()

    class Raises(Pursuit):
        def __call__(self, obs):
            if obs.t > 1.0:
                raise ZeroDivisionError("a bug of mine")
            return super().__call__(obs)

    class Nan(Pursuit):
        def __call__(self, obs):
            return (float("nan"), 0.0) if obs.t > 0.5 else (0.0, 0.0)
    """
)
PHYSICS = ("t", "robot_x", "robot_y", "robot_theta", "v", "omega", "v_ref", "omega_ref",
           "tau_r", "tau_l", "est_x", "est_y", "est_valid")  # fmt: skip


def read_trajectory(path):
    with open(path, newline="") as f:
        rows = list(csv.reader(f))
    data = np.array(rows[1:], dtype=float)
    return {name: data[:, i] for i, name in enumerate(rows[0])}


@pytest.fixture
def user_module(tmp_path, monkeypatch):
    (tmp_path / "mycontrol.py").write_text(USER)
    monkeypatch.syspath_prepend(str(tmp_path))
    yield "mycontrol"
    sys.modules.pop("mycontrol", None)


def test_the_paper_controller_as_a_class_drives_as_the_built_in_one(cli, tmp_path):
    base = ("run", "paper_circle", "--perception", "noisy", "--duration", "10", "--no-plots")
    assert cli(*base, "--out", tmp_path / "paper") == 0
    kind = 'controller.kind="stereotrack.control.observation:PaperController"'
    assert cli(*base, "--set", kind, "--out", tmp_path / "class") == 0
    a, b = (read_trajectory(tmp_path / d / "trajectory.csv") for d in ("paper", "class"))
    for col in PHYSICS:  # to the last bits of hypot (CPython's and the C library's differ)
        np.testing.assert_allclose(b[col], a[col], rtol=1e-9, atol=1e-9, err_msg=col)


def test_a_users_controller_with_its_generator_gives_the_same_bytes(cli, user_module, tmp_path):
    args = ("run", "follow_circle", "--world", "model", "--perception", "noisy", "--duration",
            "8", "--no-plots", "--set", f'controller.kind="{user_module}:Pursuit"')  # fmt: skip
    assert cli(*args, "--out", tmp_path / "a") == 0
    assert cli(*args, "--out", tmp_path / "b") == 0
    assert cli(*args, "--seed", "1", "--out", tmp_path / "c") == 0
    a, b, c = ((tmp_path / d / "trajectory.csv").read_bytes() for d in "abc")
    assert a == b and a != c
    t = read_trajectory(tmp_path / "a" / "trajectory.csv")
    # its law drove the robot: a proportional v = 1.2·(r − d_d) behind a person walking at
    # 1 m/s settles where 1.2·(r − 1) = 1, at r ≈ 1.83 m
    r = np.hypot(t["true_x"][t["t"] > 6.0], t["true_y"][t["t"] > 6.0])
    assert np.mean(r) == pytest.approx(1.0 + 1.0 / 1.2, abs=0.1)


@pytest.mark.parametrize(
    "cls, said", [("Raises", "ZeroDivisionError: a bug of mine"), ("Nan", "non-finite")]
)
def test_what_a_users_controller_gets_wrong_is_one_line(cli, user_module, tmp_path, capsys, cls,
                                                        said):  # fmt: skip
    out = tmp_path / "run"
    status = cli("run", "paper_circle", "--duration", "3", "--no-plots", "--out", out,
                 "--set", f'controller.kind="{user_module}:{cls}"')  # fmt: skip
    err = capsys.readouterr().err.strip().splitlines()
    assert status == 1
    assert len(err) == 1 and f"{user_module}:{cls}" in err[0] and said in err[0]
    rows = (out / "trajectory.csv").read_text().splitlines()
    assert len(rows) > 10 and all(len(r.split(",")) == len(rows[0].split(",")) for r in rows)


@pytest.mark.parametrize(
    "kind, said",
    [("nosuchmodule:Ctrl", "cannot import 'nosuchmodule'"), ("os:NoSuchClass", "no class"),
     ("a:b:c", "neither"), ("Pursuit", "neither")],
)  # fmt: skip
def test_a_bad_kind_is_refused_before_anything_runs(cli, tmp_path, capsys, kind, said):
    out = tmp_path / "run"
    status = cli("run", "paper_circle", "--out", out, "--set", f'controller.kind="{kind}"')
    err = capsys.readouterr().err.strip().splitlines()
    assert status == 2 and len(err) == 1 and said in err[0] and "controller.kind" in err[0]
    assert not out.exists()


def test_the_readmes_example_controller_runs_as_printed(cli, tmp_path, monkeypatch):
    """The README's controller, cut out of it as it is printed, drives a run."""
    import re
    from pathlib import Path

    readme = (Path(__file__).resolve().parents[2] / "README.md").read_text(encoding="utf-8")
    code = re.search(r"```python\n(# mine\.py.*?)```", readme, re.S).group(1)
    assert len(code.strip().splitlines()) <= 20
    (tmp_path / "mine.py").write_text(code)
    monkeypatch.syspath_prepend(str(tmp_path))
    try:
        assert cli("run", "follow_circle", "--world", "model", "--perception", "noisy",
                   "--duration", "3", "--no-plots", "--out", tmp_path / "run",
                   "--set", 'controller.kind="mine:Pursuit"') == 0  # fmt: skip
    finally:
        sys.modules.pop("mine", None)
    assert (tmp_path / "run" / "summary.json").is_file()
