"""The bad-input corpus of ``stereotrack disparity LEFT RIGHT``: the search range, the images,
the calibration and the output files, each with its outcome (refused: exit 2, one line
naming the option or file; accepted: the map written, its range printed). 64x48 noise pairs
made here."""

from __future__ import annotations

import re
from pathlib import Path

import cv2
import numpy as np
import pytest

from stereotrack.perception.calib import StereoCalibration
from stereotrack.perception.dispio import read_disparity
from stereotrack.sim.cli import main

W, H = 64, 48
K = np.array([[50.0, 0.0, 32.0], [0.0, 50.0, 24.0], [0.0, 0.0, 1.0]])
NOISE = np.random.default_rng(0).integers(0, 255, (H, W, 3), dtype=np.uint8)
MB = (
    "cam0=[50 0 32; 0 50 24; 0 0 1]\ncam1=[50 0 32; 0 50 24; 0 0 1]\ndoffs=0\nbaseline=100\n"
    "width=64\nheight=48\n"
)


@pytest.fixture
def pair(tmp_path) -> dict[str, Path]:
    """Files a case may use: a good pair, odd images, calibrations, a text file."""
    f = {"l": tmp_path / "l.png", "r": tmp_path / "r.png", "d": tmp_path}
    cv2.imwrite(str(f["l"]), NOISE)
    cv2.imwrite(str(f["r"]), np.roll(NOISE, -4, axis=1))
    for name, img in (("small", NOISE[:40, :60]), ("tiny", NOISE[:4, :4]), ("dot", NOISE[:1, :1])):
        f[name] = tmp_path / f"{name}.png"
        cv2.imwrite(str(f[name]), img)
    f["corrupt"] = tmp_path / "corrupt.png"
    f["corrupt"].write_bytes(b"\x89PNG\r\n\x1a\nnot an image")
    f["text"] = tmp_path / "notes.txt"
    f["text"].write_text("hello")
    f["calib"] = tmp_path / "calib.yaml"
    StereoCalibration.ideal(K, 0.1, (W, H)).write_opencv_yaml(f["calib"])
    text = f["calib"].read_text()
    for nd in ("0", "-16", "100000", "17", "1.5", "lots"):
        f[f"nd{nd}"] = tmp_path / f"nd{nd}.yaml"
        f[f"nd{nd}"].write_text(text + f"ndisp: {nd}\n")
        f[f"mb{nd}"] = tmp_path / f"mb{nd}" / "calib.txt"
        f[f"mb{nd}"].parent.mkdir()
        f[f"mb{nd}"].write_text(MB + f"ndisp={nd}\n")
    f["a_file"] = tmp_path / "a_file"
    f["a_file"].write_text("")
    return f


def _args(f: dict, spec: list[str]) -> list[str]:
    """``{name}`` in the case's arguments stands for the fixture's file ``name``."""
    return [re.sub(r"\{([^}]+)\}", lambda m: str(f[m.group(1)]), a) for a in spec]


OUT = ["--out", "{d}/out.pfm"]
# (id, arguments after "disparity", fragments of the error)
REFUSED = [
    (
        "range 0",
        ["{l}", "{r}", "--num-disparities", "0", *OUT],
        ["--num-disparities: must be 1 to 1024 px, got '0'"],
    ),
    (
        "range -16",
        ["{l}", "{r}", "--num-disparities", "-16", *OUT],
        ["--num-disparities: must be 1 to 1024"],
    ),
    (
        "range 100000",
        ["{l}", "{r}", "--num-disparities", "100000", *OUT],
        ["--num-disparities: must be 1 to 1024"],
    ),
    ("range 1025", ["{l}", "{r}", "--num-disparities", "1025", *OUT], ["got '1025'"]),
    (
        "range a word",
        ["{l}", "{r}", "--num-disparities", "lots", *OUT],
        ["--num-disparities: not a whole number"],
    ),
    (
        "range a fraction",
        ["{l}", "{r}", "--num-disparities", "1.5", *OUT],
        ["not a whole number: '1.5'"],
    ),
    ("range an exponent", ["{l}", "{r}", "--num-disparities", "1e3", *OUT], ["not a whole number"]),
    (
        "an unknown matcher",
        ["{l}", "{r}", "--matcher", "census", *OUT],
        ["--matcher: invalid choice: 'census'"],
    ),
    (
        "a block size option",
        ["{l}", "{r}", "--block-size", "5", *OUT],
        ["unrecognized arguments: --block-size"],
    ),
    ("no --out", ["{l}", "{r}"], ["the following arguments are required: --out"]),
    ("one image", ["{l}", *OUT], ["the following arguments are required: right"]),
    (
        "a missing left image",
        ["{d}/nope.png", "{r}", *OUT],
        ["nope.png: unreadable or truncated image"],
    ),
    ("a missing right image", ["{l}", "{d}/nope.png", *OUT], ["nope.png: unreadable"]),
    ("a folder for an image", ["{d}", "{r}", *OUT], [": unreadable or truncated image"]),
    ("a corrupt image", ["{corrupt}", "{r}", *OUT], ["corrupt.png: unreadable or truncated image"]),
    ("text for an image", ["{text}", "{r}", *OUT], ["notes.txt: unreadable"]),
    ("images of two sizes", ["{l}", "{small}", *OUT], ["size mismatch (left 64x48, right 60x40)"]),
    (
        "a 1x1 pair",
        ["{dot}", "{dot}", *OUT],
        ["dot.png: image_size: 1x1 px is smaller than the 5 px matching block"],
    ),
    ("a 4x4 pair", ["{tiny}", "{tiny}", *OUT], ["tiny.png: image_size: 4x4 px is smaller"]),
    (
        "a calibration of another size",
        ["{small}", "{small}", "--calib", "{calib}", *OUT],
        ["calib.yaml: image_size: the images are 60x40 px but the calibration is for 64x48 px"],
    ),
    (
        "a missing calibration",
        ["{l}", "{r}", "--calib", "{d}/none.yaml", *OUT],
        ["none.yaml: file: no such calibration file"],
    ),
    (
        "a calibration of unknown format",
        ["{l}", "{r}", "--calib", "{text}", *OUT],
        ["notes.txt: calibration: unknown format"],
    ),
    (
        "ndisp 0",
        ["{l}", "{r}", "--calib", "{nd0}", *OUT],
        ["nd0.yaml: ndisp: expected a positive integer, got 0"],
    ),
    (
        "ndisp -16",
        ["{l}", "{r}", "--calib", "{nd-16}", *OUT],
        ["nd-16.yaml: ndisp: expected a positive integer"],
    ),
    (
        "ndisp 100000",
        ["{l}", "{r}", "--calib", "{nd100000}", *OUT],
        ["nd100000.yaml: ndisp: at most 1024 px"],
    ),
    (
        "ndisp 1.5",
        ["{l}", "{r}", "--calib", "{nd1.5}", *OUT],
        ["nd1.5.yaml: ndisp: not an integer"],
    ),
    (
        "ndisp a word",
        ["{l}", "{r}", "--calib", "{ndlots}", *OUT],
        ["ndlots.yaml: ndisp: not an integer"],
    ),
    (
        "Middlebury ndisp 0",
        ["{l}", "{r}", "--calib", "{mb0}", *OUT],
        ["calib.txt: ndisp: expected a positive integer"],
    ),
    ("Middlebury ndisp -16", ["{l}", "{r}", "--calib", "{mb-16}", *OUT], ["calib.txt: ndisp"]),
    (
        "Middlebury ndisp 100000",
        ["{l}", "{r}", "--calib", "{mb100000}", *OUT],
        ["calib.txt: ndisp: at most 1024 px, got 100000"],
    ),
    (
        "Middlebury ndisp a word",
        ["{l}", "{r}", "--calib", "{mblots}", *OUT],
        ["calib.txt: ndisp: not a number: 'lots'"],
    ),
    (
        "an output of no format",
        ["{l}", "{r}", "--out", "{d}/out.txt"],
        ["--out", "out.txt: use one of .pfm, .npy, .png"],
    ),
    ("an output of no suffix", ["{l}", "{r}", "--out", "{d}/out"], ["use one of .pfm, .npy, .png"]),
    ("an output that is a folder", ["{l}", "{r}", "--out", "{d}"], ["--out"]),
    (
        "an output in a missing folder",
        ["{l}", "{r}", "--out", "{d}/no/out.pfm"],
        ["--out", "no/out.pfm: the folder", "does not exist"],
    ),
    (
        "an output under a file",
        ["{l}", "{r}", "--out", "{a_file}/out.pfm"],
        ["a_file is not a folder"],
    ),
    (
        "an output in /proc",
        ["{l}", "{r}", "--out", "/proc/out.pfm"],
        ["--out /proc/out.pfm: cannot write in /proc"],
    ),
    ("an empty output", ["{l}", "{r}", "--out", ""], ["--out: an empty path"]),
    (
        "a preview of no PNG",
        ["{l}", "{r}", *OUT, "--preview", "{d}/p.txt"],
        ["--preview", "p.txt: a .png file"],
    ),
    (
        "a preview that is a folder",
        ["{l}", "{r}", *OUT, "--preview", "{d}"],
        ["--preview", "is a folder"],
    ),
    (
        "a preview in a missing folder",
        ["{l}", "{r}", *OUT, "--preview", "{d}/no/p.png"],
        ["--preview", "does not exist"],
    ),
]

# (id, arguments, the range the output line states)
ACCEPTED = [
    ("the default range", ["{l}", "{r}"], "64 disparities (sgbm)"),
    ("a range of 16", ["{l}", "{r}", "--num-disparities", "16"], "16 disparities"),
    (
        "a range of 17, rounded up and said",
        ["{l}", "{r}", "--num-disparities", "17"],
        "32 disparities",
    ),
    (
        "a range of 1, rounded up and said",
        ["{l}", "{r}", "--num-disparities", "1"],
        "16 disparities",
    ),
    ("the widest range", ["{l}", "{r}", "--num-disparities", "1024"], "1024 disparities"),
    ("block matching", ["{l}", "{r}", "--matcher", "bm"], "(bm)"),
    ("the calibration's ndisp, rounded up", ["{l}", "{r}", "--calib", "{nd17}"], "32 disparities"),
    ("Middlebury's ndisp, rounded up", ["{l}", "{r}", "--calib", "{mb17}"], "32 disparities"),
    ("the option over ndisp", ["{l}", "{r}", "--calib", "{nd17}", "--num-disparities", "48"], "48"),
    ("a folder as the calibration", ["{l}", "{r}", "--calib", "{d}"], "64 disparities"),
]


def test_the_corpus_has_its_size():
    assert len(REFUSED) + len(ACCEPTED) + 4 >= 40


@pytest.mark.parametrize(
    ("spec", "fragments"), [c[1:] for c in REFUSED], ids=[c[0] for c in REFUSED]
)
def test_a_bad_disparity_input_is_refused(spec, fragments, pair, refused):
    refused("disparity", *_args(pair, spec), fragments=fragments,
            absent=[pair["d"] / "out.pfm", pair["d"] / "p.png"])  # fmt: skip
    assert not list(pair["d"].glob("*.tmp")) and not list(pair["d"].glob(".stereotrack-check-*"))


@pytest.mark.parametrize(("spec", "said"), [c[1:] for c in ACCEPTED], ids=[c[0] for c in ACCEPTED])
def test_a_good_disparity_input_writes_the_map(spec, said, pair, capsys):
    out = pair["d"] / "out.pfm"
    assert main(["disparity", *_args(pair, spec), "--out", str(out)]) == 0
    captured = capsys.readouterr()
    assert "Traceback" not in captured.err and said in captured.out, captured.out
    disparity = read_disparity(out)
    assert disparity.shape == (H, W) and np.isfinite(disparity).mean() > 0.5


@pytest.mark.parametrize("name", ["out.npy", "out.png", "OUT.PFM", "café map.pfm"])
def test_every_output_format_and_an_odd_name(name, pair, capsys):
    out = pair["d"] / name
    assert main(["disparity", str(pair["l"]), str(pair["r"]), "--out", str(out)]) == 0
    assert "Traceback" not in capsys.readouterr().err
    assert read_disparity(out).shape == (H, W)
