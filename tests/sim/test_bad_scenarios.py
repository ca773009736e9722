"""The bad-input corpus of scenario files (``stereotrack run FILE.toml``) and ``--set`` items:
each case is an input, its expected outcome and what the one-line error must name.

Refused: exit status 2, one line naming the file (or the ``--set`` item) and the key, no
traceback, no output folder. Accepted: the run finished and its summary says so. A case's
``{file}`` stands for the scenario file's path. Every run is a model-world run of 0.05 s
unless the case says otherwise."""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import pytest

from stereotrack.sim.cli import main
from stereotrack.sim.config import SCENARIO_DIR

HEAD = 'name = "case"\nduration = 0.05\n'
"""What every scenario case starts with (unless it is bytes or sets these itself)."""

POLY = '[target]\npath = "polyline"\nspeed = 1.0\n'
PERSON = '[[scene.people]]\nroute = { path = "circle", center = [0.0, 0.0], radius = 2.0 }\n'

# (id, file content after HEAD, fragments of the error besides the file)
REFUSED = [
    ("syntax error", "[controller\nd_d = 1.0\n", ["not valid TOML", "line 3"]),
    ("duplicate key", "[robot]\nmass = 1.0\nmass = 2.0\n", ["not valid TOML"]),
    ("unterminated string", 'description = "oops\n', ["not valid TOML"]),
    (
        "unknown section",
        "[controler]\nd_d = 1.0\n",
        ["controler: unknown key (did you mean controller?)"],
    ),
    ("unknown top key", "durration = 3.0\n", ["durration: unknown key (did you mean duration?)"]),
    (
        "unknown key in a section",
        "[robot]\nmas = 3.0\n",
        ["robot.mas: unknown key (did you mean robot.mass?)"],
    ),
    (
        "unknown nested key",
        '[scene.room]\nlayot = "room"\n',
        ["scene.room.layot: unknown key (did you mean scene.room.layout?)"],
    ),
    (
        "unknown key of a person",
        PERSON + "hieght = 1.7\n",
        ["scene.people.0.hieght: unknown key (did you mean scene.people.0.height?)"],
    ),
    (
        "unknown key of a route",
        '[[scene.people]]\nroute = { path = "circle", raduis = 1.0 }\n',
        ["scene.people.0.route.raduis: unknown key (did you mean scene.people.0.route.radius?)"],
    ),
    (
        "unknown key of an obstacle",
        "[[scene.obstacles]]\nposition = [1.0, 1.0]\ncolr = [1.0, 0.0, 0.0]\n",
        ["scene.obstacles.0.colr: unknown key (did you mean scene.obstacles.0.color?)"],
    ),
    ("an empty key", '"" = 1\n', ['"": unknown key']),
    (
        "a key of another path kind",
        '[target]\npath = "circle"\nwaypoints = [[0.0, 0.0], [1.0, 0.0]]\n',
        ["target.waypoints: unknown key"],
    ),
    ("a section as a value", "controller = 3\n", ["controller: Input should be a dictionary"]),
    ("a value as a section", "[seed]\nx = 1\n", ["seed: Input should be a valid integer"]),
    (
        "a list for a number",
        "[controller]\nd_d = [1.0]\n",
        ["controller.d_d: Input should be a valid number, got [1.0]"],
    ),
    (
        "a string for a number",
        '[controller]\nd_d = "1.0"\n',
        ["controller.d_d: Input should be a valid number"],
    ),
    (
        "a bool for a number",
        "[controller]\nd_d = true\n",
        ["controller.d_d: Input should be a valid number, got True"],
    ),
    (
        "a number for a bool",
        "[tracker]\nenabled = 1\n",
        ["tracker.enabled: Input should be a valid boolean"],
    ),
    ("a float seed", "seed = 1.5\n", ["seed: Input should be a valid integer"]),
    ("a negative seed", "seed = -1\n", ["seed: Input should be greater than or equal to 0"]),
    ("an unknown world", 'world = "mars"\n', ["world: Input should be 'model' or 'pybullet'"]),
    ("an unknown perception", 'perception = "psychic"\n', ["perception: Input should be"]),
    (
        "stereo on the model world",
        'perception = "stereo"\n',
        ["perception: 'stereo' needs a rendering world"],
    ),
    (
        "image noise without images",
        "[noise]\nimage_sigma = 4.0\n",
        ["noise: image noise", "needs rendered images"],
    ),
    ("negative mass", "[robot]\nmass = -1.0\n", ["robot.mass: Input should be greater than 0"]),
    (
        "absurd mass",
        "[robot]\nmass = 1e300\n",
        ["robot.mass: Input should be less than or equal to 1000"],
    ),
    ("absurd centre of mass", "[robot]\ncom_offset = 10.0\n", ["robot.com_offset"]),
    ("zero wheel radius", "[robot]\nwheel_radius = 0.0\n", ["robot.wheel_radius"]),
    (
        "zero control rate",
        "[rates]\ncontrol = 0.0\n",
        ["rates.control: Input should be greater than 0"],
    ),
    (
        "rates that do not divide",
        "[rates]\nphysics = 240.0\ncontrol = 100.0\n",
        ["rates.physics: 240.0 Hz is not a whole multiple"],
    ),
    (
        "a camera faster than control",
        "[rates]\nperception = 240.0\n",
        ["rates.control", "whole multiple"],
    ),
    ("a physics rate too high", "[rates]\nphysics = 1e6\n", ["rates.physics"]),
    (
        "a camera rate of no frames",
        "[rates]\nperception = 1e-300\n",
        ["rates.perception", "times slower"],
    ),
    ("duration zero", "duration = 0.0\n", ["duration: Input should be greater than 0"]),
    ("duration huge", "duration = 1e9\n", ["duration: Input should be less than or equal to"]),
    ("duration a string", 'duration = "long"\n', ["duration: Input should be a valid number"]),
    (
        "negative d_d",
        "[controller]\nd_d = -1.0\n",
        ["controller.d_d: Input should be greater than or equal to 0"],
    ),
    (
        "a drop rate of one",
        "[noise]\ndrop_p = 1.0\n",
        ["noise.drop_p: Input should be less than 1"],
    ),
    (
        "empty waypoints",
        POLY + "waypoints = []\n",
        ["target.waypoints: List should have at least 2 items"],
    ),
    ("one waypoint", POLY + "waypoints = [[0.0, 0.0]]\n", ["target.waypoints"]),
    (
        "waypoints with nan",
        POLY + "waypoints = [[0.0, 0.0], [nan, 1.0]]\n",
        ["target.waypoints.1.0: Input should be a finite number"],
    ),
    (
        "waypoints with inf",
        POLY + "waypoints = [[0.0, 0.0], [1.0, inf]]\n",
        ["target.waypoints.1.1"],
    ),
    (
        "3-D waypoints",
        POLY + "waypoints = [[0.0, 0.0, 0.0], [1.0, 1.0, 1.0]]\n",
        ["target.waypoints.0"],
    ),
    ("a polyline without waypoints", POLY, ["target.waypoints: missing"]),
    (
        "a loop of one point",
        POLY + "waypoints = [[1.0, 1.0], [1.0, 1.0]]\nloop = true\n",
        ["target.waypoints: a looping path needs two different points"],
    ),
    ("an unknown path kind", '[target]\npath = "spiral"\n', ["target: Input tag 'spiral'"]),
    (
        "a circle of radius 0",
        '[target]\npath = "circle"\nradius = 0.0\n',
        ["target.radius: Input should be greater than 0"],
    ),
    ("people not a list", "[scene]\npeople = 3\n", ["scene.people: Input should be a valid list"]),
    (
        "a person without a route",
        "[[scene.people]]\nheight = 1.7\n",
        ["scene.people.0.route: missing"],
    ),
    (
        "a person on one point",
        '[[scene.people]]\nroute = { path = "polyline", waypoints = [[0.0, 0.0]] }\n',
        ["scene.people.0.route.waypoints"],
    ),
    ("a person too tall", PERSON + "height = 3.5\n", ["scene.people.0.height"]),
    ("a negative crowd", "[scene.crowd]\ncount = -1\n", ["scene.crowd.count"]),
    (
        "an unknown room layout",
        '[scene.room]\nlayout = "castle"\n',
        ["scene.room.layout: Input should be 'none', 'room' or 'corridor'"],
    ),
    (
        "a clothing colour by name",
        '[scene.human.clothing]\nshirt = "purple"\n',
        ["scene.human.clothing.shirt"],
    ),
    (
        "a clothing colour out of range",
        "[scene.human.clothing]\nshirt = [2.0, 0.0, 0.0]\n",
        ["scene.human.clothing.shirt.0"],
    ),
    (
        "a clothing colour of two values",
        "[scene.human.clothing]\nshirt = [1.0, 0.0]\n",
        ["scene.human.clothing.shirt"],
    ),
    (
        "an obstacle of negative size",
        "[[scene.obstacles]]\nposition = [1.0, 1.0]\nsize = [0.5, -0.5, 1.0]\n",
        ["scene.obstacles.0.size: must be positive"],
    ),
    ("negative clutter", "[scene]\nclutter = -1\n", ["scene.clutter"]),
    ("a clutter ring inside out", "[scene]\nclutter_ring = [10.0, 6.0]\n", ["scene.clutter_ring"]),
    ("a zero baseline", "[camera]\nbaseline = 0.0\n", ["camera.baseline"]),
    (
        "a missing .fis file",
        '[controller]\ndistance_fis = "nope.fis"\n',
        ["controller.distance_fis: nope.fis: no such .fis file"],
    ),
    (
        "a .fis path that is a folder",
        '[controller]\nangle_fis = "/"\n',
        ["controller.angle_fis: /: a folder, not a .fis file"],
    ),
    (
        "an unknown shipped system",
        '[controller]\ndistance_fis = "fastest"\n',
        ["controller.distance_fis: unknown fuzzy system 'fastest'"],
    ),
    (
        "a controller kind of no module",
        '[controller]\nkind = "nosuchmodule:Ctrl"\n',
        ["controller.kind: cannot import 'nosuchmodule'"],
    ),
    (
        "a controller kind of no class",
        '[controller]\nkind = "math:pi"\n',
        ["controller.kind: module 'math' has no class 'pi'"],
    ),
    (
        "a controller kind that is no name",
        '[controller]\nkind = "not a class"\n',
        ["controller.kind"],
    ),
    ("a name with ../", 'name = "../../escape"\n', ["name: no '/'"]),
    ("a name with a NUL", 'name = "a\\u0000b"\n', ["name: no '/'"]),
    ("a name of 300 characters", f'name = "{"x" * 300}"\n', ["name: 1 to 100 characters"]),
    ("an empty name", 'name = ""\n', ["name: 1 to 100 characters"]),
    ("deeply nested tables", "[" + ".".join(["a"] * 3000) + "]\n", ["nested more than 16"]),
    (
        "deeply nested arrays",
        "a = " + "[" * 5000 + "]" * 5000 + "\n",
        ["not valid TOML: nested too deeply"],
    ),
    (
        "deeply nested inline tables",
        "a = " + "{b = " * 3000 + "1" + "}" * 3000 + "\n",
        ["nested too deeply"],
    ),
]

# bytes or special paths: (id, how to make the input from tmp_path → its path, fragments)
RAW_REFUSED = [
    (
        "a binary file",
        lambda d: _bytes(d / "bin.toml", b"\x89PNG\r\n\x1a\n\x00\xff"),
        ["not a UTF-8 text file"],
    ),
    (
        "latin-1 text",
        lambda d: _bytes(d / "l1.toml", 'name = "caf\xe9"\n'.encode("latin-1")),
        ["not a UTF-8 text file"],
    ),
    ("a folder", lambda d: _folder(d / "dir.toml"), ["a folder, not a scenario file"]),
    ("a missing file", lambda d: d / "missing.toml", ["no such scenario file"]),
    (
        "a file name of 300 characters",
        lambda d: d / ("x" * 300 + ".toml"),
        ["not a usable file name"],
    ),
    ("a shipped name mistyped", lambda d: Path("paper_circel"), ["not a shipped scenario"]),
]


def _bytes(path: Path, data: bytes) -> Path:
    path.write_bytes(data)
    return path


def _folder(path: Path) -> Path:
    path.mkdir()
    return path


def _scenario(tmp_path: Path, body: str) -> Path:
    """The case's file: ``body`` after :data:`HEAD` (what of it the body does not set)."""
    head = "".join(line + "\n" for line in HEAD.splitlines() if line.split()[0] not in body)
    path = tmp_path / "case.toml"
    path.write_text(head + body, encoding="utf-8")
    return path


def test_the_corpus_has_its_size():
    assert len(REFUSED) + len(RAW_REFUSED) + len(ACCEPTED) >= 40
    assert len(SET_REFUSED) + len(SET_ACCEPTED) >= 40


@pytest.mark.parametrize(
    ("body", "fragments"), [c[1:] for c in REFUSED], ids=[c[0] for c in REFUSED]
)
def test_a_bad_scenario_file_is_refused(body, fragments, tmp_path, refused):
    path = _scenario(tmp_path, body)
    out = tmp_path / "out"
    refused("run", path, "--out", out, "--no-plots", fragments=[f"{path}: ", *fragments],
            absent=[out])  # fmt: skip


@pytest.mark.parametrize(
    ("make", "fragments"), [c[1:] for c in RAW_REFUSED], ids=[c[0] for c in RAW_REFUSED]
)
def test_a_scenario_that_is_no_text_file_is_refused(make, fragments, tmp_path, refused):
    path = make(tmp_path)
    out = tmp_path / "out"
    refused("run", path, "--out", out, "--no-plots", fragments=[str(path)[:100], *fragments],
            absent=[out])  # fmt: skip


def test_an_unstable_robot_is_one_line_naming_the_file(tmp_path, refused):
    """A configuration that validates but blows up (a near-massless body under the paper's
    gains): one line naming the file, the time and what diverged; the rows so far kept."""
    path = _scenario(tmp_path, "[robot]\ninertia = 1e-10\n")
    out = tmp_path / "out"
    err = refused("run", path, "--out", out, "--no-plots",
                  fragments=[f"{path}: the run diverged at t = ", "unstable loop",
                             str(out / "trajectory.csv")])  # fmt: skip
    assert "Traceback" not in err and (out / "trajectory.csv").is_file()


def _copy_fis(d: Path) -> str:
    shutil.copy(Path(str(SCENARIO_DIR)).parent / "fis" / "distance.fis", d / "mine.fis")
    return '[controller]\ndistance_fis = "mine.fis"\n'


# (id, file content after HEAD or a callable(tmp_path) → content, extra args, check(summary))
ACCEPTED = [
    ("an empty file", "", ["--duration", "0.05"], lambda s: s["duration"] < 0.1),
    ("comments and CRLF", "# a comment\r\n[controller]  # the gains\r\nd_d = 0.5\r\n", [], None),
    ("a byte-order mark", "\ufeff" + HEAD, [], None),
    ("whole numbers for floats", "[controller]\nd_d = 1\n[start]\nx = -2\n", [], None),
    (
        "rates of 1 Hz",
        "duration = 3.0\n[rates]\nphysics = 1.0\ncontrol = 1.0\nperception = 1.0\n",
        [],
        lambda s: s["duration"] == pytest.approx(3.0),
    ),
    (
        "frames nearly all dropped, in bursts",
        "[noise]\ndrop_p = 0.999999999\ndrop_burst_p_stay = 0.9999999999\n",
        [],
        None,
    ),
    ("a name in Unicode", 'name = "café-ü"\nduration = 0.05\n', [], None),
    ("a relative .fis path beside the file", _copy_fis, [], None),
    ("a far start", "[start]\nx = 1e6\ny = -1e6\n", [], None),
    (
        "a huge seed",
        "seed = 99999999999999999999\n",
        [],
        lambda s: s["seed"] == 99999999999999999999,
    ),
]


@pytest.mark.parametrize(
    ("body", "args", "check"), [c[1:] for c in ACCEPTED], ids=[c[0] for c in ACCEPTED]
)
def test_an_odd_but_good_scenario_runs(body, args, check, tmp_path, capsys):
    text = body(tmp_path) if callable(body) else body
    path = tmp_path / "case.toml"
    if text.startswith("\ufeff"):
        path.write_bytes(text.encode("utf-8"))
    else:  # the case's text as it is when it or the arguments set the duration
        verbatim = "duration" in text or "--duration" in args
        path.write_text(text if verbatim else HEAD + text, encoding="utf-8")
    out = tmp_path / "out"
    assert main(["run", str(path), "--out", str(out), "--no-plots", *args]) == 0
    assert "Traceback" not in capsys.readouterr().err
    summary = json.loads((out / "summary.json").read_text())
    assert summary["interrupted"] is False
    if check is not None:
        assert check(summary), summary


# ------------------------------------------------------------------ --set items
# (id, the --set item, fragments after "--set 'ITEM': ")
SET_REFUSED = [
    ("no =", "controller.d_d", ["expected KEY=VALUE"]),
    ("no key", "=1", ["expected KEY=VALUE"]),
    ("a blank key", " =1", ["expected KEY=VALUE"]),
    (
        "an empty value",
        "controller.d_d=",
        ["controller.d_d: Input should be a valid number, got ''"],
    ),
    ("two =", "controller.d_d==1", ["controller.d_d: Input should be a valid number"]),
    ("an empty part", "controller..d_d=1", ["malformed key 'controller..d_d'"]),
    ("a leading dot", ".d_d=1", ["malformed key"]),
    ("a trailing dot", "controller.=1", ["malformed key"]),
    ("only dots", "..=1", ["malformed key"]),
    (
        "a mistyped key",
        "controller.dd=1",
        ["controller.dd: unknown key (did you mean controller.d_d?)"],
    ),
    (
        "a mistyped section",
        "contoller.d_d=1",
        ["contoller: unknown key (did you mean controller?)"],
    ),
    ("a key of another section", "robot.d_d=1", ["robot.d_d: unknown key"]),
    ("the section of another key", "controller.mass=1", ["controller.mass: unknown key"]),
    ("upper case", "CONTROLLER.D_D=1", ["CONTROLLER: unknown key"]),
    (
        "a list for a number",
        "controller.d_d=[1.0]",
        ["controller.d_d: Input should be a valid number, got [1.0]"],
    ),
    (
        "a table for a number",
        "controller.d_d={a=1}",
        ["controller.d_d: Input should be a valid number"],
    ),
    (
        "a bool for a number",
        "controller.d_d=true",
        ["controller.d_d: Input should be a valid number, got True"],
    ),
    (
        "a quoted number",
        'controller.d_d="1.0"',
        ["controller.d_d: Input should be a valid number, got '1.0'"],
    ),
    ("a word for a number", "controller.d_d=one", ["got 'one'"]),
    ("a decimal comma", "controller.d_d=1,0", ["got '1,0'"]),
    ("a truncated exponent", "noise.drop_p=0.5e", ["got '0.5e'"]),
    (
        "an overflowing number",
        "controller.d_d=1e400",
        ["controller.d_d: Input should be a finite number"],
    ),
    ("a NUL value", "controller.d_d=\x00", ["controller.d_d: Input should be a valid number"]),
    ("a float seed", "seed=1.0", ["seed: Input should be a valid integer, got 1.0"]),
    ("an exponent seed", "seed=1e3", ["seed: Input should be a valid integer"]),
    ("a negative seed", "seed=-3", ["seed: Input should be greater than or equal to 0"]),
    ("a float count", "scene.clutter=1.5", ["scene.clutter: Input should be a valid integer"]),
    ("yes for a bool", "tracker.enabled=yes", ["tracker.enabled: Input should be a valid boolean"]),
    ("Python's True", "filter.enabled=True", ["filter.enabled: Input should be a valid boolean"]),
    ("a value for a section", "controller=1", ["controller: Input should be a dictionary"]),
    ("a list for a section", "rates=[240, 120, 30]", ["rates: Input should be a dictionary"]),
    ("a section under a value", "controller.d_d.x=1", ["'d_d' is a value, not a section"]),
    ("a section under the duration", "duration.x=1", ["'duration' is a value, not a section"]),
    ("an unknown path kind", "target.path=spiral", ["target: Input tag 'spiral'"]),
    ("a path kind the file's keys do not fit", 'target.path="polyline"', ["target."]),
    ("a bare layout name", "scene.room.layout=castle", ["scene.room.layout: Input should be"]),
    ("people as a number", "scene.people=3", ["scene.people: Input should be a valid list"]),
    ("a person of no route", "scene.people=[{height=1.7}]", ["scene.people.0.route: missing"]),
    (
        "a colour of two values",
        "scene.human.clothing.shirt=[1.0,0.0]",
        ["scene.human.clothing.shirt"],
    ),
    (
        "a colour out of range",
        "scene.human.clothing.shirt=[2.0,0.0,0.0]",
        ["scene.human.clothing.shirt.0"],
    ),
    ("a name with a slash", 'name="a/b"', ["name: no '/'"]),
    ("a bare name going up", "name=../x", ["name: no '/'"]),
    (
        "a huge duration",
        "duration=1e7",
        ["duration: Input should be less than or equal to 1000000"],
    ),
    ("a negative duration", "duration=-1", ["duration: Input should be greater than 0"]),
    ("an absurd mass", "robot.mass=1e300", ["robot.mass"]),
    ("a slow camera", "rates.perception=1e-300", ["rates.perception"]),
    (
        "a value nested too deeply",
        "x=" + "[" * 3000 + "]" * 3000,
        ["the value is nested too deeply"],
    ),
    ("a key of 3000 parts", "a." * 3000 + "b=1", ["the key has more than 16 parts"]),
    ("a key of 300 characters", "x" * 300 + "=1", ["unknown key"]),
    (
        "a missing .fis file",
        'controller.distance_fis="/nonexistent/x.fis"',
        ["controller.distance_fis: /nonexistent/x.fis: no such .fis file"],
    ),
    (
        "a .fis that is no fuzzy system",
        'controller.distance_fis="/etc/hostname"',
        ["controller.distance_fis: /etc/hostname: "],
    ),
    (
        "a controller kind that fails",
        'controller.kind="os:system"',
        ["controller.kind: os:system(config, rng) failed"],
    ),
    (
        "stereo on the model world",
        'perception="stereo"',
        ["perception: 'stereo' needs a rendering world"],
    ),
]

# (id, the --set item, check(summary) or None)
SET_ACCEPTED = [
    ("spaces round =", "controller.d_d = 0.5", None),
    ("a TOML comment", "controller.d_d=0.5 # half a metre", None),
    ("a trailing newline", "controller.d_d=0.5\n", None),
    ("a whole number for a float", "start.x=1", None),
    ("a hex integer", "scene.clutter=0x0", None),
    ("underscores in a number", "controller.torque_limit=1_000.0", None),
    ("an empty list of people", "scene.people=[]", None),
    ("a description", 'description="any text, even = and #"', None),
    ("the seed", "seed=7", lambda s: s["seed"] == 7),
]


@pytest.mark.parametrize(
    ("item", "fragments"), [c[1:] for c in SET_REFUSED], ids=[c[0] for c in SET_REFUSED]
)
def test_a_bad_set_item_is_refused_naming_it(item, fragments, tmp_path, refused):
    out = tmp_path / "out"
    head = f"--set {item!r}" if len(item) < 100 else "--set '"
    refused("run", "paper_circle", "--set", "duration=0.05", "--set", item, "--out", out,
            "--no-plots", fragments=[head, *fragments], absent=[out])  # fmt: skip


def test_a_flag_is_named_as_typed(tmp_path, refused):
    out = tmp_path / "out"
    needs = "perception: 'stereo' needs"
    args = ["--out", out, "--no-plots"]
    refused("run", "paper_circle", "--perception", "stereo", *args,
            fragments=[f"error: --perception stereo: {needs}"], absent=[out])  # fmt: skip
    refused("run", "follow_circle", "--world", "model", *args,
            fragments=[f"error: --world model: {needs}"], absent=[out])  # fmt: skip


@pytest.mark.parametrize(
    ("item", "check"), [c[1:] for c in SET_ACCEPTED], ids=[c[0] for c in SET_ACCEPTED]
)
def test_an_odd_but_good_set_item_is_taken(item, check, tmp_path, capsys):
    out = tmp_path / "out"
    args = ["run", "paper_circle", "--duration", "0.05", "--set", item, "--out", str(out)]
    assert main([*args, "--no-plots"]) == 0
    assert "Traceback" not in capsys.readouterr().err
    summary = json.loads((out / "summary.json").read_text())
    if check is not None:
        assert check(summary), summary
