"""The bad-input corpus of sweep specs (``stereotrack sweep SPEC.toml``) and of output paths
(``--out``, ``--json``, ``--plot``, ``--mcap`` of every command), each case with its outcome.

Refused: exit status 2, one line naming the spec and its key (or the option and the path),
no traceback, nothing made: no output folder, no run. Accepted: the sweep or run finished.
An unwritable place is /proc (root writes through chmod); the chmod case runs only when the
tests do not run as root."""

from __future__ import annotations

import os
from pathlib import Path

import pytest

from stereotrack.sim.cli import main

HEAD = 'scenario = "paper_circle"\nduration = 0.05\n'
GRID = '[grid]\n"controller.d_d" = [0.0, 0.5]\n'

# (id, the spec, extra arguments, fragments after "SPEC: ")
SPEC_REFUSED = [
    ("a syntax error", "scenario = \n", [], ["not valid TOML"]),
    ("an empty spec", "", [], ["scenario: missing"]),
    ("no scenario", "duration = 0.05\n", [], ["scenario: missing"]),
    (
        "an empty scenario list",
        "scenario = []\n",
        [],
        ["scenario: expected a name or a non-empty list"],
    ),
    ("a number for the scenario", "scenario = 3\n", [], ["scenario: expected a name"]),
    (
        "a mixed scenario list",
        'scenario = ["paper_circle", 3]\n',
        [],
        ["scenario: expected names or paths"],
    ),
    (
        "a mistyped scenario",
        'scenario = "paper_circel"\n',
        [],
        ["scenario: paper_circel: not a shipped scenario"],
    ),
    (
        "a missing scenario file",
        'scenario = "nope.toml"\n',
        [],
        ["scenario: nope.toml: no such scenario file"],
    ),
    ("seed for seeds", HEAD + "seed = [0]\n", [], ["seed: unknown key (did you mean seeds?"]),
    ("gird for grid", HEAD + "gird = {}\n", [], ["gird: unknown key (did you mean grid?"]),
    (
        "an unknown world",
        HEAD + 'world = "mars"\n',
        [],
        ["world: one of model, pybullet, got 'mars'"],
    ),
    (
        "a number for perception",
        HEAD + "perception = 3\n",
        [],
        ["perception: one of ideal, noisy, stereo"],
    ),
    (
        "stereo on the model world",
        HEAD + 'perception = "stereo"\n',
        [],
        ["perception: 'stereo' needs a rendering world"],
    ),
    (
        "duration 0",
        'scenario = "paper_circle"\nduration = 0\n',
        [],
        ["duration: a positive number of seconds, got 0"],
    ),
    (
        "a negative duration",
        'scenario = "paper_circle"\nduration = -1.0\n',
        [],
        ["duration: a positive number"],
    ),
    (
        "a nan duration",
        'scenario = "paper_circle"\nduration = nan\n',
        [],
        ["duration: a positive number of seconds, got nan"],
    ),
    (
        "a string duration",
        'scenario = "paper_circle"\nduration = "1"\n',
        [],
        ["duration: a positive number"],
    ),
    (
        "a huge duration",
        'scenario = "paper_circle"\nduration = 1e9\n',
        [],
        ["duration: Input should be less than or equal to 1000000"],
    ),
    ("no seeds", HEAD + "seeds = []\n", [], ["seeds: a non-empty list"]),
    ("a seed for seeds", HEAD + "seeds = 3\n", [], ["seeds: a non-empty list"]),
    ("a negative seed", HEAD + "seeds = [-1]\n", [], ["seeds: whole numbers >= 0, got -1"]),
    ("a fractional seed", HEAD + "seeds = [0.5]\n", [], ["seeds: whole numbers >= 0, got 0.5"]),
    ("a bool seed", HEAD + "seeds = [true]\n", [], ["seeds: whole numbers >= 0, got True"]),
    ("a repeated seed", HEAD + "seeds = [1, 1]\n", [], ["seeds: repeated seed in [1, 1]"]),
    (
        "a grid that is a list",
        HEAD + "grid = [1, 2]\n",
        [],
        ["grid: a table of dotted config keys"],
    ),
    (
        "a mistyped grid key",
        HEAD + '[grid]\n"controller.dd" = [0.0]\n',
        [],
        ["grid.controller.dd = 0.0: controller.dd: unknown key (did you mean controller.d_d?)"],
    ),
    (
        "a mistyped grid section",
        HEAD + '[grid]\n"controler.d_d" = [0.0]\n',
        [],
        ["controler: unknown key (did you mean controller?)"],
    ),
    (
        "a grid value not a list",
        HEAD + '[grid]\n"controller.d_d" = 0.5\n',
        [],
        ["grid.controller.d_d: a list of values, got 0.5"],
    ),
    (
        "an empty grid list",
        HEAD + '[grid]\n"controller.d_d" = []\n',
        [],
        ["grid.controller.d_d: empty list"],
    ),
    (
        "nan in a grid",
        HEAD + '[grid]\n"controller.d_d" = [0.0, nan]\n',
        [],
        ["grid.controller.d_d = nan: controller.d_d: Input should be a finite number"],
    ),
    ("inf in a grid", HEAD + '[grid]\n"noise.sigma_d" = [inf]\n', [], ["grid.noise.sigma_d = inf"]),
    (
        "a string in a grid",
        HEAD + '[grid]\n"controller.d_d" = [0.5, "a"]\n',
        [],
        ['grid.controller.d_d = "a"'],
    ),
    (
        "a list in a grid",
        HEAD + '[grid]\n"controller.d_d" = [[0.5]]\n',
        [],
        ["grid.controller.d_d = [0.5]"],
    ),
    (
        "a repeated grid value",
        HEAD + '[grid]\n"controller.d_d" = [0.5, 0.5]\n',
        [],
        ["grid.controller.d_d: repeated value 0.5"],
    ),
    (
        "a grid table unquoted",
        HEAD + "[grid.controller]\nd_d = [0.5]\n",
        [],
        ["grid.controller: quote dotted keys"],
    ),
    (
        "the seed in the grid",
        HEAD + "[grid]\nseed = [1, 2]\n",
        [],
        ["grid.seed: set 'seed' at the top level"],
    ),
    (
        "the duration in the grid",
        HEAD + "[grid]\nduration = [1.0]\n",
        [],
        ["grid.duration: set 'duration' at the top level"],
    ),
    ("an empty grid key", HEAD + '[grid]\n"" = [1.0]\n', [], ["grid.'': not a dotted config key"]),
    (
        "a grid key with an empty part",
        HEAD + '[grid]\n"controller..d_d" = [1.0]\n',
        [],
        ["not a dotted config key"],
    ),
    (
        "a grid key under a value",
        HEAD + '[grid]\n"controller.d_d.x" = [1.0]\n',
        [],
        ["'d_d' is a value, not a section"],
    ),
    (
        "a path kind in the grid",
        HEAD + '[grid]\n"target.path" = ["polyline"]\n',
        [],
        ['grid.target.path = "polyline": target.waypoints: missing'],
    ),
    ("deep tables", "[" + ".".join(["a"] * 3000) + "]\n", [], ["nested more than 16"]),
    ("deep arrays", "a = " + "[" * 5000 + "]" * 5000 + "\n", [], ["nested too deeply"]),
    ("no workers", HEAD, ["--workers", "0"], ["--workers: must be >= 1, got 0"]),
    ("negative workers", HEAD, ["--workers", "-1"], ["--workers: must be >= 1"]),
    ("words for workers", HEAD, ["--workers", "two"], ["--workers: invalid int value: 'two'"]),
    ("an unknown executor", HEAD, ["--executor", "slurm"], ["--executor: invalid choice: 'slurm'"]),
    (
        "a scheduler without dask",
        HEAD,
        ["--scheduler", "tcp://127.0.0.1:1"],
        ["--scheduler: only with --executor dask"],
    ),
]


def test_the_corpus_has_its_size():
    assert len(SPEC_REFUSED) + len(SPEC_OTHER) + 2 >= 40
    assert len(OUT_REFUSED) + len(OUT_ACCEPTED) >= 40


@pytest.mark.parametrize(
    ("text", "args", "fragments"), [c[1:] for c in SPEC_REFUSED], ids=[c[0] for c in SPEC_REFUSED]
)
def test_a_bad_sweep_spec_is_refused(text, args, fragments, tmp_path, refused):
    spec = tmp_path / "spec.toml"
    spec.write_text(text)
    out = tmp_path / "out"
    at = [] if args else [f"{spec}: "]  # a bad option is the option's, not the spec's
    refused("sweep", spec, "--out", out, *args, fragments=[*at, *fragments], absent=[out])


def _bytes(path: Path, data: bytes) -> Path:
    path.write_bytes(data)
    return path


# (id, the spec's path from tmp_path, fragments)
SPEC_OTHER = [
    (
        "a binary spec",
        lambda d: _bytes(d / "s.toml", b"\xff\xfe\x00"),
        ["s.toml: not a UTF-8 text file"],
    ),
    ("a missing spec", lambda d: d / "nope.toml", ["nope.toml: no such file"]),
    ("a folder for the spec", lambda d: d, [": a folder, not a TOML file"]),
    ("an empty spec path", lambda d: "", ["spec: an empty path"]),
]


@pytest.mark.parametrize(
    ("make", "fragments"), [c[1:] for c in SPEC_OTHER], ids=[c[0] for c in SPEC_OTHER]
)
def test_a_spec_that_is_no_file_is_refused(make, fragments, tmp_path, refused):
    out = tmp_path / "out"
    refused("sweep", make(tmp_path), "--out", out, fragments=fragments, absent=[out])


def test_odd_but_good_specs_sweep(tmp_path, capsys):
    """A spec with a BOM, CRLF and comments, a scenario path beside it and whole numbers in
    the grid; and a spec with no grid: one run per seed."""
    (tmp_path / "mine.toml").write_text('name = "mine"\nduration = 0.05\n')
    spec = tmp_path / "a.toml"
    spec.write_bytes(("\ufeff# a sweep\r\nscenario = [\"mine.toml\"]\r\nseeds = [0]\r\n"
                      '[grid]\r\n"controller.d_d" = [0, 1]  # metres\r\n').encode())  # fmt: skip
    assert main(["sweep", str(spec), "--out", str(tmp_path / "a"), "--workers", "1"]) == 0
    assert "2 runs" in capsys.readouterr().out
    spec = tmp_path / "b.toml"
    spec.write_text(HEAD + "seeds = [0, 99999999999999999999]\n")
    assert main(["sweep", str(spec), "--out", str(tmp_path / "b"), "--workers", "1"]) == 0
    captured = capsys.readouterr()
    assert "2 runs" in captured.out and "Traceback" not in captured.err


# ------------------------------------------------------------------ output paths
RUN = ["run", "paper_circle", "--duration", "0.05", "--no-plots"]
FIS = ["fis", "angle"]
CAL = ["calibrate", "{other}", "{other}", "--board", "9x6", "--square", "0.025"]


def _paths(d: Path) -> dict[str, str]:
    """What an output case may name: a file, a folder with a finished run, a folder of other
    files, and places that are not: /proc, under a file, names too long."""
    (d / "a_file").write_text("x")
    (d / "other").mkdir()
    (d / "other" / "notes.txt").write_text("x")
    return {"d": str(d), "file": str(d / "a_file"), "other": str(d / "other"),
            "long": str(d / ("x" * 300)), "deep": str(d / "a" / "b" / "c")}  # fmt: skip


# (id, arguments, fragments); "{d}" etc. from _paths
OUT_REFUSED = [
    ("run: --out a file", [*RUN, "--out", "{file}"], ["--out {file}: exists and is not a folder"]),
    (
        "run: --out under a file",
        [*RUN, "--out", "{file}/run"],
        ["--out {file}/run: {file} is a file, not a folder"],
    ),
    (
        "run: --out in /proc",
        [*RUN, "--out", "/proc/stereotrack-run"],
        ["--out /proc/stereotrack-run: cannot write in /proc"],
    ),
    (
        "run: --out /dev/null",
        [*RUN, "--out", "/dev/null"],
        ["--out /dev/null: exists and is not a folder"],
    ),
    ("run: --out empty", [*RUN, "--out", ""], ["--out: an empty path"]),
    ("run: --out a blank", [*RUN, "--out", "  "], ["--out: an empty path"]),
    ("run: --out with a NUL", [*RUN, "--out", "{d}/a\x00b"], ["--out: a NUL byte in the path"]),
    ("run: --out too long a name", [*RUN, "--out", "{long}"], ["--out", "not a usable path"]),
    (
        "run: --mcap a folder",
        [*RUN, "--out", "{d}/r", "--mcap", "{d}"],
        ["--mcap {d}: is a folder"],
    ),
    (
        "run: --mcap in a missing folder",
        [*RUN, "--out", "{d}/r", "--mcap", "{d}/no/x.mcap"],
        ["--mcap {d}/no/x.mcap: no such folder"],
    ),
    (
        "run: --mcap in /proc",
        [*RUN, "--out", "{d}/r", "--mcap", "/proc/x.mcap"],
        ["--mcap /proc/x.mcap: cannot write in /proc"],
    ),
    (
        "run: --mcap under a file",
        [*RUN, "--out", "{d}/r", "--mcap", "{file}/x.mcap"],
        ["--mcap", "no such folder"],
    ),
    ("run: --rerun a folder", [*RUN, "--out", "{d}/r", "--rerun", "{d}"], ["--rerun"]),
    (
        "step: --out a file",
        ["step", "--out", "{file}"],
        ["--out {file}: exists and is not a folder"],
    ),
    (
        "step: --out in /proc",
        ["step", "--out", "/proc/stereotrack-step"],
        ["cannot write in /proc"],
    ),
    ("step: --out under a file", ["step", "--out", "{file}/step"], ["is a file, not a folder"]),
    (
        "sweep: --out a file",
        ["sweep", "{spec}", "--out", "{file}"],
        ["--out {file}: exists and is not a folder"],
    ),
    (
        "sweep: --out in /proc",
        ["sweep", "{spec}", "--out", "/proc/stereotrack-sweep"],
        ["cannot write in /proc"],
    ),
    (
        "sweep: --out under a file",
        ["sweep", "{spec}", "--out", "{file}/sweep"],
        ["is a file, not a folder"],
    ),
    (
        "tune: --out a file",
        ["tune", "pd", "--out", "{file}", "--generations", "1"],
        ["--out {file}: exists and is not a folder"],
    ),
    (
        "tune: --out in /proc",
        ["tune", "pd", "--out", "/proc/stereotrack-tune", "--generations", "1"],
        ["cannot write in /proc"],
    ),
    ("bench: --json a folder", ["bench", "--quick", "--json", "{d}"], ["--json {d}: is a folder"]),
    (
        "bench: --json in a missing folder",
        ["bench", "--quick", "--json", "{d}/no/b.json"],
        ["--json", "does not exist"],
    ),
    (
        "bench: --json in /proc",
        ["bench", "--quick", "--json", "/proc/b.json"],
        ["--json /proc/b.json: cannot write in /proc"],
    ),
    ("fis: --plot a folder", [*FIS, "--plot", "{d}"], ["--plot {d}: is a folder"]),
    (
        "fis: --plot in a missing folder",
        [*FIS, "--plot", "{d}/no/a.png"],
        ["--plot", "does not exist"],
    ),
    (
        "fis: --plot of no image format",
        [*FIS, "--plot", "{d}/a.txt"],
        ["--plot {d}/a.txt: use one of .png"],
    ),
    ("fis: --plot in /proc", [*FIS, "--plot", "/proc/a.png"], ["cannot write in /proc"]),
    ("fis: a missing file", ["fis", "{d}/nope.fis"], ["nope.fis: no such .fis file"]),
    ("fis: a folder", ["fis", "{d}"], [": a folder, not a .fis file"]),
    ("process: --out a folder", ["process", "{data}", "--out", "{d}"], ["--out {d}: is a folder"]),
    (
        "process: --out in a missing folder",
        ["process", "{data}", "--out", "{d}/no/e.csv"],
        ["does not exist"],
    ),
    (
        "process: --out under a file",
        ["process", "{data}", "--out", "{file}/e.csv"],
        ["is not a folder"],
    ),
    (
        "process: --out in /proc",
        ["process", "{data}", "--out", "/proc/e.csv"],
        ["--out /proc/e.csv: cannot write in /proc"],
    ),
    (
        "process: --out of too long a name",
        ["process", "{data}", "--out", "{long}.csv"],
        ["--out", "too long"],
    ),
    (
        "export: not a run",
        ["export", "{other}", "--mcap", "{d}/e.mcap"],
        ["{other}: not a run folder"],
    ),
    ("export: --mcap a folder", ["export", "{run}", "--mcap", "{d}"], ["--mcap {d}: is a folder"]),
    (
        "calibrate: --out in a missing folder",
        [*CAL, "--out", "{d}/no/c.yaml"],
        ["--out {d}/no/c.yaml: the folder"],
    ),
    ("calibrate: --out a folder", [*CAL, "--out", "{d}"], ["--out {d}: is a folder"]),
    ("calibrate: --out in /proc", [*CAL, "--out", "/proc/c.yaml"], ["cannot write in /proc"]),
    (
        "calibrate: too many k terms",
        [*CAL, "--k-coefficients", "99"],
        ["calibrate: --k-coefficients: "],
    ),
    (
        "run: an existing run",
        [*RUN, "--out", "{run}"],
        ["--out {run}: already holds a run (trajectory.csv)"],
    ),
    (
        "run: an unfinished run",
        [*RUN, "--out", "{unfinished}"],
        ["already holds an unfinished run (no summary.json)"],
    ),
]

# (id, arguments, what must exist after)
OUT_ACCEPTED = [
    ("run: --out in missing folders", [*RUN, "--out", "{deep}"], "{deep}/summary.json"),
    ("run: --out a folder of other files", [*RUN, "--out", "{other}"], "{other}/summary.json"),
    (
        "run: --out with spaces and Unicode",
        [*RUN, "--out", "{d}/my runs/ü 1"],
        "{d}/my runs/ü 1/summary.json",
    ),
    ("fis: --plot a PDF", [*FIS, "--plot", "{d}/angle.pdf"], "{d}/angle.pdf"),
]


@pytest.fixture(scope="module")
def finished(tmp_path_factory) -> dict[str, str]:
    """A finished run, an unfinished one, a dataset and a sweep spec for the cases to name."""
    d = tmp_path_factory.mktemp("outputs")
    run = d / "run"
    assert main([*RUN, "--out", str(run)]) == 0
    unfinished = d / "unfinished"
    unfinished.mkdir()
    (unfinished / "trajectory.csv").write_text("t\n")
    spec = d / "spec.toml"
    spec.write_text(HEAD)
    return {"run": str(run), "unfinished": str(unfinished), "spec": str(spec)}


def _fill(spec: list[str], names: dict[str, str]) -> list[str]:
    out = []
    for a in spec:
        for k, v in names.items():
            a = a.replace("{" + k + "}", v)
        out.append(a)
    return out


@pytest.mark.parametrize(
    ("spec", "fragments"), [c[1:] for c in OUT_REFUSED], ids=[c[0] for c in OUT_REFUSED]
)
def test_an_output_path_that_cannot_be_used_is_refused_first(spec, fragments, finished, tmp_path,
                                                            refused):  # fmt: skip
    names = {**_paths(tmp_path), **finished}
    if spec[0] == "process":
        names["data"] = _dataset(tmp_path)
    before = sorted(p.name for p in tmp_path.iterdir())
    refused(*_fill(spec, names), fragments=_fill(fragments, names))
    assert sorted(p.name for p in tmp_path.iterdir()) == before  # nothing made, no check file


def _dataset(tmp_path: Path) -> str:
    """The finished run's frames are not dumped (model world): a tiny dataset of its own."""
    import cv2
    import numpy as np

    from stereotrack.perception.calib import StereoCalibration

    d = tmp_path / "data"
    for side in ("left", "right"):
        (d / side).mkdir(parents=True)
        cv2.imwrite(str(d / side / "000000.png"), np.zeros((48, 64, 3), np.uint8))
    K = [[50.0, 0.0, 32.0], [0.0, 50.0, 24.0], [0.0, 0.0, 1.0]]
    StereoCalibration.ideal(K, 0.1, (64, 48)).write_opencv_yaml(d / "calib.yaml")
    return str(d)


@pytest.mark.parametrize(
    ("spec", "made"), [c[1:] for c in OUT_ACCEPTED], ids=[c[0] for c in OUT_ACCEPTED]
)
def test_an_odd_but_good_output_path_is_written(spec, made, tmp_path, capsys):
    names = _paths(tmp_path)
    assert main(_fill(spec, names)) == 0
    assert "Traceback" not in capsys.readouterr().err
    assert Path(_fill([made], names)[0]).exists()


@pytest.mark.skipif(os.geteuid() == 0, reason="root writes into a folder chmod makes read-only")
def test_a_read_only_folder_is_refused(tmp_path, refused):
    ro = tmp_path / "ro"
    ro.mkdir()
    ro.chmod(0o500)
    try:
        refused(*RUN, "--out", ro / "run", fragments=[f"--out {ro / 'run'}: cannot write in"])
        refused("fis", "angle", "--plot", ro / "a.png", fragments=["--plot", "not writable"])
    finally:
        ro.chmod(0o700)
